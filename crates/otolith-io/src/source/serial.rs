//! `serial:PATH[@BAUD]`: newline-terminated text lines from a microcontroller. When the
//! device goes away (unplugged) the source says so, waits and reopens it; the tracker
//! keeps its state.

use super::{Feed, SourceOptions, POLL, REOPEN_INTERVAL};
use crate::text_line::LineReader;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Instant;

fn open(path: &Path, baud: u32) -> Result<Box<dyn serialport::SerialPort>, String> {
    serialport::new(path.to_string_lossy(), baud)
        .timeout(POLL)
        .open()
        .map_err(|e| format!("{}: {e}", path.display()))
}

pub(super) fn start(path: PathBuf, baud: u32, options: SourceOptions, feed: Feed) -> Result<JoinHandle<()>, String> {
    let mut port = Some(open(&path, baud)?);
    Ok(std::thread::Builder::new()
        .name("otolith-serial".into())
        .spawn(move || {
            let mut reader = LineReader::new(options.columns, options.units);
            let mut buffer = [0u8; 4096];
            let mut malformed = 0;
            while !feed.stopping() {
                let Some(device) = port.as_mut() else {
                    std::thread::sleep(REOPEN_INTERVAL);
                    if let Ok(device) = open(&path, baud) {
                        feed.say("reopened");
                        feed.count(&feed.stats.reopened, 1);
                        port = Some(device);
                    }
                    continue;
                };
                match device.read(&mut buffer) {
                    Ok(0) => {}
                    Ok(n) => {
                        let at = Instant::now();
                        let mut alive = true;
                        reader.push_bytes(&buffer[..n], |sample| alive &= feed.send(sample, at));
                        while malformed < reader.malformed {
                            malformed += 1;
                            feed.malformed(reader.last_error.as_deref().unwrap_or("bad line"));
                        }
                        if !alive {
                            return;
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => {
                        feed.say(&format!("{e}; waiting for the device to return"));
                        port = None;
                    }
                }
            }
        })
        .expect("spawning a source thread"))
}
