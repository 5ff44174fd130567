//! Sources: each runs on its own thread, turns bytes into samples and hands them to the
//! live loop through a bounded queue, stamped with their arrival time.
//!
//! A real-time source never waits for the loop: when the queue is full the sample is
//! counted as lost (`overflow`). A file replayed at `@max` has no deadline and waits.
//! Everything a source rejects is counted in [`SourceStats`]; the first few rejections are
//! explained on stderr, then only counted.

mod file;
mod rift_hid;
mod serial;
mod udp;

pub use rift_hid::list_rifts;

use crate::spec::{Pace, SourceSpec};
use crate::text_line::{Columns, Units};
use otolith::Sample;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Samples the queue between a source and the loop holds.
pub const QUEUE_CAPACITY: usize = 1 << 14;
/// How long a blocking read waits before checking whether to stop.
pub(crate) const POLL: Duration = Duration::from_millis(50);
/// How long to wait before reopening a device that went away.
pub(crate) const REOPEN_INTERVAL: Duration = Duration::from_millis(500);
/// Rejections explained on stderr before they are only counted.
const MESSAGES: u64 = 5;

/// Options of the text and Rift sources.
#[derive(Debug, Clone, Default)]
pub struct SourceOptions {
    /// Columns of header-less text streams (`--columns`).
    pub columns: Option<Columns>,
    /// Units of the firmware (`--units`).
    pub units: Units,
    /// Where `rift` writes the raw reports it reads (`--record-raw`).
    pub record_raw: Option<PathBuf>,
}

/// What a source counted.
#[derive(Debug, Default)]
pub struct SourceStats {
    /// Samples handed to the loop.
    pub samples: AtomicU64,
    /// Samples the device took that never arrived (Rift counts and clock jumps).
    pub lost: AtomicU64,
    /// Samples dropped because the loop's queue was full.
    pub overflow: AtomicU64,
    /// Lines, reports or datagrams that could not be used.
    pub malformed: AtomicU64,
    /// Bytes skipped while looking for the start of a report.
    pub garbage_bytes: AtomicU64,
    /// Times the device was reopened after it went away.
    pub reopened: AtomicU64,
}

impl SourceStats {
    fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }

    /// A plain copy of the counts.
    pub fn snapshot(&self) -> SourceCounts {
        SourceCounts {
            samples: Self::get(&self.samples),
            lost: Self::get(&self.lost),
            overflow: Self::get(&self.overflow),
            malformed: Self::get(&self.malformed),
            garbage_bytes: Self::get(&self.garbage_bytes),
            reopened: Self::get(&self.reopened),
        }
    }
}

/// [`SourceStats`] as plain numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[allow(missing_docs)]
pub struct SourceCounts {
    pub samples: u64,
    pub lost: u64,
    pub overflow: u64,
    pub malformed: u64,
    pub garbage_bytes: u64,
    pub reopened: u64,
}

/// A sample and the moment its bytes arrived.
#[derive(Debug, Clone, Copy)]
pub struct Arrival {
    /// The sample (time NaN when the stream has no clock: the loop stamps it).
    pub sample: Sample,
    /// When it arrived.
    pub at: Instant,
}

/// The sending half a source thread works with.
pub(crate) struct Feed {
    sender: SyncSender<Arrival>,
    realtime: bool,
    pub stats: Arc<SourceStats>,
    pub stop: Arc<AtomicBool>,
    name: String,
}

impl Feed {
    /// Hands a sample to the loop; false when the loop is gone (stop).
    pub fn send(&self, sample: Sample, at: Instant) -> bool {
        let arrival = Arrival { sample, at };
        let ok = if self.realtime {
            match self.sender.try_send(arrival) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) => {
                    self.stats.overflow.fetch_add(1, Ordering::Relaxed);
                    return true;
                }
                Err(TrySendError::Disconnected(_)) => false,
            }
        } else {
            self.sender.send(arrival).is_ok()
        };
        if ok {
            self.stats.samples.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }

    /// Whether the loop asked the source to stop.
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Counts a rejected unit (line, report, datagram) and explains the first few.
    pub fn malformed(&self, why: &str) {
        let n = self.stats.malformed.fetch_add(1, Ordering::Relaxed) + 1;
        if n <= MESSAGES {
            crate::message(&format!("{}: skipped: {why}", self.name));
            if n == MESSAGES {
                crate::message(&format!("{}: further skipped input is only counted", self.name));
            }
        }
    }

    /// Adds to a counter.
    pub fn count(&self, counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }

    /// A message about the source.
    pub fn say(&self, text: &str) {
        crate::message(&format!("{}: {text}", self.name));
    }

    /// Sleeps until `deadline` unless asked to stop; false when stopping.
    pub fn wait_until(&self, deadline: Instant) -> bool {
        loop {
            if self.stopping() {
                return false;
            }
            let now = Instant::now();
            if now >= deadline {
                return true;
            }
            std::thread::sleep((deadline - now).min(POLL));
        }
    }
}

/// Longest jump ahead in a file's time stamps that replay waits for, s of the file's time;
/// a longer one (a clock reset, a corrupt stamp) restarts the pacing at the new time.
pub(crate) const MAX_PACED_JUMP_S: f64 = 3600.0;

/// Paces samples of a file by their own timestamps.
pub(crate) struct Pacer {
    pace: Pace,
    start: Option<(f64, Instant)>,
    previous_t_s: Option<f64>,
}

impl Pacer {
    pub fn new(pace: Pace) -> Self {
        Self { pace, start: None, previous_t_s: None }
    }

    /// Waits until the sample at `t_s` is due; false when stopping.
    pub fn wait(&mut self, feed: &Feed, t_s: f64) -> bool {
        let Pace::Speed(speed) = self.pace else { return !feed.stopping() };
        if !t_s.is_finite() {
            return !feed.stopping();
        }
        let &mut (t0, wall0) = self.start.get_or_insert((t_s, Instant::now()));
        let previous_t_s = self.previous_t_s.replace(t_s).unwrap_or(t_s);
        let ahead_s = (t_s - t0) / speed;
        let due = Duration::try_from_secs_f64(ahead_s).ok().and_then(|ahead| wall0.checked_add(ahead));
        match due {
            Some(due) if t_s - previous_t_s <= MAX_PACED_JUMP_S => feed.wait_until(due),
            _ => {
                // Time went backwards, or jumped further ahead than is worth waiting for
                // (a time stamp of 1e300 s, a clock reset): restart the pacing clock here.
                self.start = Some((t_s, Instant::now()));
                !feed.stopping()
            }
        }
    }
}

/// A running source: its queue, its counts and its thread.
pub struct RunningSource {
    /// Samples as they arrive.
    pub receiver: Receiver<Arrival>,
    /// What the source counted.
    pub stats: Arc<SourceStats>,
    /// The source's thread; ends when the source ends or is asked to stop.
    pub thread: JoinHandle<()>,
}

/// Opens `spec` (errors that a user can fix — no such file, port busy — are returned now)
/// and starts its thread. `overwrite`: `options.record_raw` may replace an existing
/// regular file ([`crate::output_file`]).
pub fn start(
    spec: &SourceSpec,
    options: &SourceOptions,
    overwrite: bool,
    stop: Arc<AtomicBool>,
) -> Result<RunningSource, String> {
    let (sender, receiver) = sync_channel(QUEUE_CAPACITY);
    let stats = Arc::new(SourceStats::default());
    let name = match spec {
        SourceSpec::Replay(p, _) => format!("replay:{}", p.display()),
        SourceSpec::RiftDump(p, _) => format!("rift-dump:{}", p.display()),
        SourceSpec::Serial(p, _) => format!("serial:{}", p.display()),
        SourceSpec::Udp(a) => format!("udp:{a}"),
        SourceSpec::FreePie(a) => format!("freepie:{a}"),
        SourceSpec::Rift => "rift".into(),
        SourceSpec::Memory(..) => "memory".into(),
    };
    let feed = Feed { sender, realtime: spec.is_realtime(), stats: stats.clone(), stop, name };
    let options = options.clone();
    let thread = match spec.clone() {
        SourceSpec::Replay(path, pace) => file::start_replay(&path, pace, options, feed)?,
        SourceSpec::RiftDump(path, pace) => file::start_rift_dump(&path, pace, feed)?,
        SourceSpec::Memory(samples, pace) => file::start_memory(samples, pace, feed),
        SourceSpec::Serial(path, baud) => serial::start(path, baud, options, feed)?,
        SourceSpec::Udp(address) => udp::start_text(address, options, feed)?,
        SourceSpec::FreePie(address) => udp::start_freepie(address, feed)?,
        SourceSpec::Rift => rift_hid::start(options, overwrite, feed)?,
    };
    Ok(RunningSource { receiver, stats, thread })
}

/// Feeds Rift reports through a decoder into the loop; shared by `rift` and `rift-dump`.
pub(crate) struct RiftFeed {
    decoder: crate::rift::RiftDecoder,
    samples: Vec<Sample>,
}

impl RiftFeed {
    pub fn new() -> Self {
        Self { decoder: crate::rift::RiftDecoder::new(), samples: Vec::with_capacity(3) }
    }

    /// Decodes one report; returns the time of its last sample (for pacing) and whether
    /// to go on. `pace` runs before the samples are sent.
    pub fn report(&mut self, feed: &Feed, bytes: &[u8], mut pace: impl FnMut(f64) -> bool) -> bool {
        let report = match crate::rift::parse_report(bytes) {
            Ok(report) => report,
            Err(error) => {
                feed.malformed(&error.to_string());
                return true;
            }
        };
        let missed = self.decoder.decode(&report, &mut self.samples);
        feed.count(&feed.stats.lost, missed);
        let Some(last) = self.samples.last() else { return true };
        if !pace(last.t_s) {
            return false;
        }
        let at = Instant::now();
        self.samples.iter().all(|s| feed.send(*s, at))
    }

    /// The device was reopened: its clock restarted.
    pub fn resync(&mut self) {
        self.decoder.resync();
    }
}
