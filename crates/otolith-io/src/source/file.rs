//! File and memory sources: `replay:FILE`, `rift-dump:FILE`, and samples in memory.

use super::{Feed, Pacer, RiftFeed, SourceOptions};
use crate::rift::DumpSplitter;
use crate::spec::Pace;
use crate::text_line::{Columns, LineReader};
use otolith::Sample;
use std::path::Path;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Instant;

fn read(path: &Path) -> Result<Vec<u8>, String> {
    std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))
}

fn spawn(name: &str, body: impl FnOnce() + Send + 'static) -> JoinHandle<()> {
    std::thread::Builder::new().name(name.into()).spawn(body).expect("spawning a source thread")
}

/// A recording CSV paced by its timestamps. Lines are read as a stream would be: a
/// malformed one is counted and skipped.
pub(super) fn start_replay(path: &Path, pace: Pace, options: SourceOptions, feed: Feed) -> Result<JoinHandle<()>, String> {
    let bytes = read(path)?;
    let text = String::from_utf8(bytes).map_err(|_| format!("{}: not UTF-8 text", path.display()))?;
    // A file's header is checked now: a file that is not a recording is one error, not a
    // stream of skipped lines.
    let mut columns = options.columns;
    let mut first_row = 0;
    if columns.is_none() {
        let (number, header) = text
            .split_inclusive('\n')
            .enumerate()
            .find(|(_, line)| !otolith::recording::is_ignored(line))
            .ok_or_else(|| format!("{}: no header line", path.display()))?;
        columns = Some(Columns::parse(header.trim_end()).map_err(|e| format!("{}:{}: {e}", path.display(), number + 1))?);
        first_row = number + 1;
    }
    Ok(spawn("otolith-replay", move || {
        let mut reader = LineReader::new(columns, options.units);
        let mut pacer = Pacer::new(pace);
        let mut malformed = 0;
        for (number, line) in text.split_inclusive('\n').enumerate().skip(first_row) {
            let sample = reader.line(line.trim_end_matches(['\n', '\r']), line.ends_with('\n'));
            if reader.malformed > malformed {
                malformed = reader.malformed;
                feed.malformed(&format!("line {}: {}", number + 1, reader.last_error.as_deref().unwrap_or("")));
            }
            let Some(sample) = sample else { continue };
            if !pacer.wait(&feed, sample.t_s) || !feed.send(sample, Instant::now()) {
                return;
            }
        }
    }))
}

/// Raw Rift reports back to back, paced by the device clock.
pub(super) fn start_rift_dump(path: &Path, pace: Pace, feed: Feed) -> Result<JoinHandle<()>, String> {
    let bytes = read(path)?;
    Ok(spawn("otolith-rift-dump", move || {
        let mut splitter = DumpSplitter::new();
        splitter.push(&bytes);
        let mut rift = RiftFeed::new();
        let mut pacer = Pacer::new(pace);
        let mut garbage = 0;
        loop {
            let Some(report) = splitter.next_report() else { break };
            let mut bytes = [0u8; crate::rift::DK2_REPORT_LEN];
            let len = report.len();
            bytes[..len].copy_from_slice(report);
            let report = &bytes[..len];
            if splitter.garbage_bytes > garbage {
                feed.malformed(&format!("{} bytes that start no report", splitter.garbage_bytes - garbage));
                feed.count(&feed.stats.garbage_bytes, splitter.garbage_bytes - garbage);
                garbage = splitter.garbage_bytes;
            }
            if !rift.report(&feed, report, |t_s| pacer.wait(&feed, t_s)) {
                return;
            }
        }
        if splitter.garbage_bytes > garbage {
            feed.count(&feed.stats.garbage_bytes, splitter.garbage_bytes - garbage);
            feed.malformed("bytes that start no report");
        }
        if splitter.remainder() > 0 {
            feed.malformed(&format!("truncated last report ({} bytes)", splitter.remainder()));
        }
    }))
}

/// Samples in memory, paced by their timestamps.
pub(super) fn start_memory(samples: Arc<Vec<Sample>>, pace: Pace, feed: Feed) -> JoinHandle<()> {
    spawn("otolith-memory", move || {
        let mut pacer = Pacer::new(pace);
        for sample in samples.iter() {
            if !pacer.wait(&feed, sample.t_s) || !feed.send(*sample, Instant::now()) {
                return;
            }
        }
    })
}
