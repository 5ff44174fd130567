//! `jsonl:PATH` / `jsonl:-`: one JSON object per sample (see [`crate::pose::Pose::write_json`]).
//! A file is written as the stream arrives, so an existing one is refused by the caller
//! unless forced; stdout is flushed after each batch so that a pipe sees every line.

use super::{drain, SinkReport};
use crate::pose::Pose;
use std::io::Write;
use std::path::PathBuf;
use std::sync::mpsc::Receiver;
use std::thread::JoinHandle;

pub(super) fn start(path: Option<PathBuf>, receiver: Receiver<Pose>, name: String) -> Result<JoinHandle<SinkReport>, String> {
    let mut out: Box<dyn Write + Send> = match &path {
        None => Box::new(std::io::stdout()),
        Some(path) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(path).map_err(|e| format!("{name}: {e}"))?,
        )),
    };
    Ok(std::thread::Builder::new()
        .name("otolith-jsonl".into())
        .spawn(move || {
            let mut report = SinkReport { name: name.clone(), ..SinkReport::default() };
            let mut batch = Vec::new();
            let mut text = String::new();
            while drain(&receiver, &mut batch) {
                text.clear();
                for pose in &batch {
                    pose.write_json(&mut text);
                    text.push('\n');
                }
                if let Err(e) = out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
                    let why = if e.kind() == std::io::ErrorKind::BrokenPipe { "the reader went away".into() } else { e.to_string() };
                    crate::message(&format!("{name}: {why}; dropping this sink"));
                    report.closed = Some(why);
                    break;
                }
                for pose in &batch {
                    report.latencies.record(pose.arrival.elapsed());
                }
                report.written += batch.len() as u64;
            }
            report
        })
        .expect("spawning a sink thread"))
}
