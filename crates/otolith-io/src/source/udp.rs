//! `udp:` (text lines, one or several per datagram) and `freepie:` (FreePIE's Android IMU
//! packets) over UDP.

use super::{Feed, SourceOptions, POLL};
use crate::text_line::LineReader;
use std::net::{SocketAddr, UdpSocket};
use std::thread::JoinHandle;
use std::time::Instant;

/// Largest datagram read; a longer one is truncated by the socket and then fails to parse.
const DATAGRAM: usize = 65_536;

fn bind(address: SocketAddr) -> Result<UdpSocket, String> {
    let socket = UdpSocket::bind(address).map_err(|e| format!("udp {address}: {e}"))?;
    socket.set_read_timeout(Some(POLL)).map_err(|e| e.to_string())?;
    Ok(socket)
}

fn run(address: SocketAddr, name: &str, feed: Feed, mut datagram: impl FnMut(&Feed, &[u8], Instant) -> bool + Send + 'static) -> Result<JoinHandle<()>, String> {
    let socket = bind(address)?;
    Ok(std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            let mut buffer = vec![0u8; DATAGRAM];
            while !feed.stopping() {
                match socket.recv_from(&mut buffer) {
                    Ok((n, _)) => {
                        if !datagram(&feed, &buffer[..n], Instant::now()) {
                            return;
                        }
                    }
                    Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted) => {}
                    Err(e) => {
                        feed.say(&format!("{e}"));
                        std::thread::sleep(POLL);
                    }
                }
            }
        })
        .expect("spawning a source thread"))
}

pub(super) fn start_text(address: SocketAddr, options: SourceOptions, feed: Feed) -> Result<JoinHandle<()>, String> {
    let mut reader = LineReader::new(options.columns, options.units);
    let mut malformed = 0;
    run(address, "otolith-udp", feed, move |feed, bytes, at| {
        let mut alive = true;
        reader.push_datagram(bytes, |sample| alive &= feed.send(sample, at));
        while malformed < reader.malformed {
            malformed += 1;
            feed.malformed(reader.last_error.as_deref().unwrap_or("bad line"));
        }
        alive
    })
}

pub(super) fn start_freepie(address: SocketAddr, feed: Feed) -> Result<JoinHandle<()>, String> {
    run(address, "otolith-freepie", feed, |feed, bytes, at| match crate::freepie::parse_datagram(bytes) {
        Ok(sample) => feed.send(sample, at),
        Err(error) => {
            feed.malformed(&error.to_string());
            true
        }
    })
}
