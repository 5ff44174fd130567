//! `ws:[HOST:]PORT`: a WebSocket server (tungstenite) that streams the poses' JSON at up to
//! 60 Hz on `/ws` and serves the page (`web/`, three.js vendored with its licence) on `/`.
//! A client may send the text `recentre`. A client that stops reading (its unsent
//! buffer above [`MAX_CLIENT_BUFFER`]) or goes away is dropped; the others go on.

use super::SinkReport;
use crate::pose::Pose;
use crate::Control;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// Unsent bytes a client may have queued before it is dropped.
pub const MAX_CLIENT_BUFFER: usize = 1 << 20;

/// The files of the page: path, content type, bytes.
const FILES: [(&str, &str, &[u8]); 4] = [
    ("/", "text/html; charset=utf-8", include_bytes!("../../web/index.html")),
    ("/app.js", "text/javascript; charset=utf-8", include_bytes!("../../web/app.js")),
    ("/three.module.min.js", "text/javascript; charset=utf-8", include_bytes!("../../web/vendor/three.module.min.js")),
    ("/three.LICENSE", "text/plain; charset=utf-8", include_bytes!("../../web/vendor/three.LICENSE")),
];

type Clients = Arc<Mutex<Vec<WebSocket<TcpStream>>>>;

fn request_path(stream: &TcpStream) -> Option<String> {
    let mut head = [0u8; 1024];
    let n = stream.peek(&mut head).ok()?;
    let text = std::str::from_utf8(&head[..n]).ok()?;
    let mut parts = text.split_whitespace();
    (parts.next()? == "GET").then(|| parts.next().map(str::to_owned))?
}

fn serve_file(mut stream: TcpStream, path: &str) {
    // Read the request head (peeked above) so the client sees a clean close.
    let mut head = Vec::new();
    let mut byte = [0u8; 512];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") && head.len() < 16 * 1024 {
        match stream.read(&mut byte) {
            Ok(0) | Err(_) => break,
            Ok(n) => head.extend_from_slice(&byte[..n]),
        }
    }
    let path = path.split('?').next().unwrap_or("/");
    let response = match FILES.iter().find(|(p, _, _)| *p == path || (*p == "/" && path == "/index.html")) {
        Some((_, kind, body)) => {
            let mut r = format!("HTTP/1.1 200 OK\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-cache\r\nConnection: close\r\n\r\n", body.len()).into_bytes();
            r.extend_from_slice(body);
            r
        }
        None => b"HTTP/1.1 404 Not Found\r\nContent-Length: 10\r\nConnection: close\r\n\r\nnot found\n".to_vec(),
    };
    let _ = stream.write_all(&response);
}

fn accept_loop(listener: TcpListener, clients: Clients, stop: Arc<AtomicBool>, served: Arc<AtomicU64>) {
    while !stop.load(Ordering::Relaxed) {
        let stream = match listener.accept() {
            Ok((stream, _)) => stream,
            Err(_) => {
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
        };
        let _ = stream.set_nonblocking(false);
        let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
        let _ = stream.set_write_timeout(Some(Duration::from_secs(2)));
        let _ = stream.set_nodelay(true);
        match request_path(&stream) {
            Some(path) if path == "/ws" => {
                let config = WebSocketConfig::default().max_write_buffer_size(MAX_CLIENT_BUFFER);
                if let Ok(ws) = tungstenite::accept_with_config(stream, Some(config)) {
                    if ws.get_ref().set_nonblocking(true).is_ok() {
                        served.fetch_add(1, Ordering::Relaxed);
                        clients.lock().expect("clients").push(ws);
                    }
                }
            }
            Some(path) => serve_file(stream, &path),
            None => {}
        }
    }
}

fn would_block(error: &tungstenite::Error) -> bool {
    matches!(error, tungstenite::Error::Io(e) if e.kind() == std::io::ErrorKind::WouldBlock)
}

/// Sends `text` to every client and reads what they sent; drops the clients that fail.
fn broadcast(clients: &Clients, text: Option<&str>, control: &Control) -> bool {
    let mut clients = clients.lock().expect("clients");
    let mut any = false;
    clients.retain_mut(|ws| {
        if let Some(text) = text {
            match ws.send(Message::text(text)) {
                Ok(()) => any = true,
                Err(e) if would_block(&e) => {}
                Err(_) => return false,
            }
        }
        loop {
            match ws.read() {
                Ok(Message::Text(t)) => {
                    if t.as_str().trim() == "recentre" {
                        control.request_recentre();
                    }
                }
                Ok(Message::Close(_)) => return false,
                Ok(_) => {}
                Err(e) if would_block(&e) => return true,
                Err(_) => return false,
            }
        }
    });
    any
}

pub(super) fn start(address: SocketAddr, receiver: Receiver<Pose>, name: String, control: Arc<Control>) -> Result<JoinHandle<SinkReport>, String> {
    let listener = TcpListener::bind(address).map_err(|e| format!("{name}: {e}"))?;
    listener.set_nonblocking(true).map_err(|e| e.to_string())?;
    let bound = listener.local_addr().map_err(|e| e.to_string())?;
    crate::message(&format!("page at http://{bound}/ (stream on ws://{bound}/ws)"));
    let clients: Clients = Arc::new(Mutex::new(Vec::new()));
    let stop = Arc::new(AtomicBool::new(false));
    let served = Arc::new(AtomicU64::new(0));
    let acceptor = {
        let (clients, stop, served) = (clients.clone(), stop.clone(), served.clone());
        std::thread::Builder::new()
            .name("otolith-ws-accept".into())
            .spawn(move || accept_loop(listener, clients, stop, served))
            .map_err(|e| e.to_string())?
    };
    Ok(std::thread::Builder::new()
        .name("otolith-ws".into())
        .spawn(move || {
            let mut report = SinkReport { name, ..SinkReport::default() };
            let mut text = String::new();
            loop {
                match receiver.recv_timeout(Duration::from_millis(50)) {
                    Ok(mut pose) => {
                        while let Ok(newer) = receiver.try_recv() {
                            pose = newer;
                        }
                        text.clear();
                        pose.write_json(&mut text);
                        if broadcast(&clients, Some(&text), &control) {
                            report.written += 1;
                            report.latencies.record(pose.arrival.elapsed());
                        }
                    }
                    Err(RecvTimeoutError::Timeout) => {
                        broadcast(&clients, None, &control);
                    }
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
            stop.store(true, Ordering::Relaxed);
            let _ = acceptor.join();
            for mut ws in clients.lock().expect("clients").drain(..) {
                let _ = ws.close(None);
                let _ = ws.flush();
            }
            report.note = Some(format!("{} clients", served.load(Ordering::Relaxed)));
            report
        })
        .expect("spawning a sink thread"))
}
