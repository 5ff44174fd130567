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
    /// `blocking` makes the loop wait for a full queue (replays at `@max`); `overwrite`
    /// lets a file sink replace an existing regular file ([`crate::output_file`]).
    pub fn start(spec: &SinkSpec, control: Arc<Control>, blocking: bool, overwrite: bool) -> Result<Self, String> {
        let (sender, receiver) = sync_channel(QUEUE_CAPACITY);
        let name = spec.name();
        let thread = match spec {
            SinkSpec::Jsonl(path) => jsonl::start(path.clone(), overwrite, receiver, name.clone())?,
            SinkSpec::Opentrack(address, _) => opentrack::start(*address, receiver, name.clone())?,
            SinkSpec::Ws(address) => ws::start(*address, receiver, name.clone(), control)?,
        };
        Ok(Self::running(name, sender, thread, spec.rate_hz(), blocking))
    }

    fn running(name: String, sender: SyncSender<Pose>, thread: JoinHandle<SinkReport>, rate_hz: Option<f64>, blocking: bool) -> Self {
        Self {
            name,
            sender: Some(sender),
            thread,
            min_interval_s: rate_hz.map(|r| 1.0 / r),
            last_t_s: f64::NEG_INFINITY,
            dropped: 0,
            blocking,
        }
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

#[cfg(test)]
mod tests {
    use super::{jsonl, sync_channel, Sink, QUEUE_CAPACITY};
    use crate::output_frame::OutputFrame;
    use crate::pose::Pose;
    use std::io::{Error, ErrorKind, Write};
    use std::sync::{Arc, Mutex};

    /// A consumer that went away: every write fails.
    struct Gone;
    impl Write for Gone {
        fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
            Err(Error::from(ErrorKind::BrokenPipe))
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// A consumer that keeps every line.
    #[derive(Clone, Default)]
    struct Kept(Arc<Mutex<Vec<u8>>>);
    impl Write for Kept {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(bytes);
            Ok(bytes.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn jsonl_sink(out: Box<dyn Write + Send>, name: &str) -> Sink {
        let (sender, receiver) = sync_channel(QUEUE_CAPACITY);
        Sink::running(name.into(), sender, jsonl::spawn(out, receiver, name.into()), None, true)
    }

    #[test]
    fn a_dead_sink_is_dropped_and_the_others_go_on() {
        let mut tracker = otolith::Tracker::new(otolith::Params::default()).unwrap();
        let sample = otolith::Sample::new(0.0, otolith::Vector3::zeros(), otolith::Vector3::new(0.0, 0.0, 9.81));
        let diagnostics = tracker.update(&sample).diagnostics;
        let kept = Kept::default();
        let mut sinks = [jsonl_sink(Box::new(Gone), "gone"), jsonl_sink(Box::new(kept.clone()), "kept")];
        let poses = 2 * QUEUE_CAPACITY;
        for i in 0..poses {
            let pose = Pose {
                t_s: i as f64 * 1e-3,
                arrival: std::time::Instant::now(),
                frame: OutputFrame::Enu,
                quaternion: [1.0, 0.0, 0.0, 0.0],
                predicted: None,
                position: None,
                opentrack_angles_deg: [0.0; 3],
                opentrack_position_cm: [0.0; 3],
                diagnostics,
                mag_calibrations: 0,
            };
            // Blocking sinks: a dead one must not make the loop wait for it.
            sinks.iter_mut().for_each(|sink| sink.offer(&pose));
        }
        let [gone, kept_sink] = sinks;
        let gone = gone.finish();
        assert_eq!(gone.closed.as_deref(), Some("the reader went away"));
        assert_eq!(gone.written, 0);
        assert_eq!(kept_sink.finish().written, poses as u64);
        assert_eq!(kept.0.lock().unwrap().iter().filter(|&&b| b == b'\n').count(), poses);
    }
}
