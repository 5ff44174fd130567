//! Sinks: each runs on its own thread behind a bounded queue, so that none can slow the
//! tracker. A full queue drops that sink's output (counted); a sink whose consumer is gone
//! (closed pipe, failed write) ends its thread with a message and the others go on.
//! Each sink measures the latency from a sample's arrival to the end of its write.

mod jsonl;
pub mod opentrack;
mod ws;

use crate::latency::Latencies;
use crate::pose::Pose;
use crate::spec::SinkSpec;
use crate::Control;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Outputs a sink's queue holds.
pub const QUEUE_CAPACITY: usize = 4096;

/// What a sink did.
#[derive(Debug, Clone, Default)]
pub struct SinkReport {
    /// The sink's name (`jsonl:-`, `opentrack:127.0.0.1:4242@250`…).
    pub name: String,
    /// Outputs written.
    pub written: u64,
    /// Outputs dropped because the sink's queue was full (it was too slow).
    pub dropped: u64,
    /// Why the sink stopped early, if it did.
    pub closed: Option<String>,
    /// Latency from arrival to write.
    pub latencies: Latencies,
    /// Extra counts of the sink (ws: clients served).
    pub note: Option<String>,
}

/// A running sink as the loop sees it.
pub struct Sink {
    name: String,
    sender: Option<SyncSender<Pose>>,
    thread: JoinHandle<SinkReport>,
    min_interval_s: Option<f64>,
    last_t_s: f64,
    dropped: u64,
    blocking: bool,
}

impl Sink {
    /// Opens the sink (errors a user can fix come back now) and starts its thread.
    /// `blocking` makes the loop wait for a full queue (replays at `@max`).
    pub fn start(spec: &SinkSpec, control: Arc<Control>, blocking: bool) -> Result<Self, String> {
        let (sender, receiver) = sync_channel(QUEUE_CAPACITY);
        let name = spec.name();
        let thread = match spec {
            SinkSpec::Jsonl(path) => jsonl::start(path.clone(), receiver, name.clone())?,
            SinkSpec::Opentrack(address, _) => opentrack::start(*address, receiver, name.clone())?,
            SinkSpec::Ws(address) => ws::start(*address, receiver, name.clone(), control)?,
        };
        Ok(Self {
            name,
            sender: Some(sender),
            thread,
            min_interval_s: spec.rate_hz().map(|r| 1.0 / r),
            last_t_s: f64::NEG_INFINITY,
            dropped: 0,
            blocking,
        })
    }

    /// Offers a pose: sent when the sink's rate allows, never waiting unless blocking.
    pub fn offer(&mut self, pose: &Pose) {
        let Some(sender) = &self.sender else { return };
        if let Some(interval) = self.min_interval_s {
            // Rates are in sample time; a clock that jumped back restarts the schedule.
            if pose.t_s - self.last_t_s < interval * 0.999 && pose.t_s >= self.last_t_s {
                return;
            }
        }
        self.last_t_s = pose.t_s;
        let gone = if self.blocking {
            sender.send(*pose).is_err()
        } else {
            match sender.try_send(*pose) {
                Ok(()) => false,
                Err(TrySendError::Full(_)) => {
                    self.dropped += 1;
                    false
                }
                Err(TrySendError::Disconnected(_)) => true,
            }
        };
        if gone {
            // The thread ended and said why; stop offering.
            self.sender = None;
        }
    }

    /// Closes the queue and waits for the thread's report.
    pub fn finish(mut self) -> SinkReport {
        self.sender = None;
        let mut report = self.thread.join().unwrap_or_else(|_| SinkReport {
            name: self.name.clone(),
            closed: Some("the sink's thread panicked".into()),
            ..SinkReport::default()
        });
        report.dropped += self.dropped;
        report
    }
}

/// Receives everything that is queued: blocks for the first, then takes the rest.
pub(crate) fn drain(receiver: &Receiver<Pose>, batch: &mut Vec<Pose>) -> bool {
    batch.clear();
    match receiver.recv() {
        Ok(pose) => batch.push(pose),
        Err(_) => return false,
    }
    while let Ok(pose) = receiver.try_recv() {
        batch.push(pose);
    }
    true
}
