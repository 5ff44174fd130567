//! `jsonl:PATH` / `jsonl:-`: one JSON object per sample (see [`crate::pose::Pose::write_json`]).
//! A file is written as the stream arrives, opened by [`crate::output_file`]'s rule (an
//! existing one is replaced only when asked, and only a regular file); stdout is flushed after
//! each batch so that a pipe sees every line.

use super::{drain, SinkReport};
use crate::pose::Pose;
use std::io::Write;
use std::path::PathBuf;
use std::sync::mpsc::Receiver;
use std::thread::JoinHandle;

pub(super) fn start(
    path: Option<PathBuf>,
    overwrite: bool,
    receiver: Receiver<Pose>,
    name: String,
) -> Result<JoinHandle<SinkReport>, String> {
    let out: Box<dyn Write + Send> = match &path {
        None => Box::new(std::io::stdout()),
        Some(path) => Box::new(std::io::BufWriter::new(
            crate::output_file::create(path, overwrite, "--sink")?,
        )),
    };
    Ok(spawn(out, receiver, name))
}

/// The sink's thread, writing to `out` until the queue closes or a write fails.
pub(super) fn spawn(mut out: Box<dyn Write + Send>, receiver: Receiver<Pose>, name: String) -> JoinHandle<SinkReport> {
    std::thread::Builder::new()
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
        .expect("spawning a sink thread")
}
