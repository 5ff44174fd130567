//! The live loop: samples from one source through one tracker into any number of sinks.
//!
//! The loop owns the tracker and does per sample: stamp the time (arrival time for streams
//! without a clock), `update`, optionally `predict`, the output frame (mount, recentre,
//! convention), and offer the pose to each sink at that sink's rate. It never waits for a
//! sink (see [`crate::sink`]) unless the source is a file at `@max`, which has no deadline.
//! It stops when the source ends, at `duration_s`, or when [`Control::stop`] is called
//! (Ctrl-C in the CLI), and returns a [`Summary`].

use crate::latency::{Latencies, LatencyStats};
use crate::output_frame::{opentrack_angles_deg, opentrack_position_cm, world_from_head, OutputFrame};
use crate::pose::Pose;
use crate::sink::{Sink, SinkReport};
use crate::source::{self, SourceCounts, SourceOptions};
use crate::spec::{SinkSpec, SourceSpec};
use crate::Control;
use otolith::frames::rotation_about_up;
use otolith::tracker::Counts;
use otolith::{Params, Tracker, UnitQuaternion, Vector3};
use otolith::serde_forms::{Named, OneOf};
use std::sync::atomic::Ordering;
use std::sync::mpsc::RecvTimeoutError;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What recentring resets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recentre {
    /// Heading only: the head's current forward becomes forward; up stays up.
    Yaw,
    /// The whole orientation: the current pose becomes the identity.
    Full,
}

impl Named for Recentre {
    const WHAT: &'static str = "recentre mode";
    const ALL: &'static [Self] = &[Self::Yaw, Self::Full];
    /// The `--recentre` name (the one name table).
    fn name(self) -> &'static str {
        match self {
            Self::Yaw => "yaw",
            Self::Full => "full",
        }
    }
}

impl Recentre {
    /// From the `--recentre` name.
    pub fn from_name(name: &str) -> Result<Self, String> {
        <Self as Named>::from_name(name)
            .ok_or_else(|| format!("--recentre: {name:?} is not {}", OneOf::<Self>(core::marker::PhantomData)))
    }
}

/// Everything a live run needs.
#[derive(Debug, Clone)]
pub struct LiveConfig {
    /// Where samples come from.
    pub source: SourceSpec,
    /// Options of the source.
    pub source_options: SourceOptions,
    /// Where poses go.
    pub sinks: Vec<SinkSpec>,
    /// The tracker's parameters.
    pub params: Params,
    /// Prediction horizon, s (`--predict`).
    pub predict_s: Option<f64>,
    /// Output convention (`--frame`).
    pub frame: OutputFrame,
    /// `head_from_sensor` (`--mount`).
    pub mount: UnitQuaternion<f64>,
    /// What a recentre resets.
    pub recentre: Recentre,
    /// Stop after this many seconds of wall time.
    pub duration_s: Option<f64>,
    /// A source silent this long is reported (once per silence), s.
    pub quiet_after_s: f64,
    /// Ask for real-time priority for the loop's threads ([`crate::realtime`]).
    pub realtime: bool,
    /// Hand the tracker's calibration out through [`Control::calibration`] this often, s
    /// (None: never; the caller still gets the tracker back at the end).
    pub calibration_every_s: Option<f64>,
    /// Let the files the run writes (`jsonl:PATH` sinks, `--record-raw`) replace existing
    /// regular files (`--force`; [`crate::output_file`]).
    pub overwrite: bool,
}

impl LiveConfig {
    /// A configuration with the defaults of the CLI.
    pub fn new(source: SourceSpec, sinks: Vec<SinkSpec>) -> Self {
        Self {
            source,
            source_options: SourceOptions::default(),
            sinks,
            params: Params::default(),
            predict_s: None,
            frame: OutputFrame::Enu,
            mount: UnitQuaternion::identity(),
            recentre: Recentre::Yaw,
            duration_s: None,
            quiet_after_s: 1.0,
            realtime: true,
            calibration_every_s: None,
            overwrite: false,
        }
    }
}

/// One sink in the summary.
#[derive(Debug, Clone)]
pub struct SinkSummary {
    /// Its name.
    pub name: String,
    /// Outputs written.
    pub written: u64,
    /// Outputs dropped (queue full: the sink was too slow).
    pub dropped: u64,
    /// Why it stopped early, if it did.
    pub closed: Option<String>,
    /// Sink-specific counts.
    pub note: Option<String>,
    /// Arrival-to-write latency.
    pub latency: LatencyStats,
}

/// What a live run did.
#[derive(Debug, Clone)]
pub struct Summary {
    /// Wall time of the run, s.
    pub duration_s: f64,
    /// What the source counted.
    pub source: SourceCounts,
    /// What the tracker counted.
    pub tracker: Counts,
    /// Samples the loop tracked.
    pub samples_out: u64,
    /// Times the source went quiet for longer than `quiet_after_s`.
    pub quiet_periods: u64,
    /// Recentres done.
    pub recentres: u64,
    /// Each sink.
    pub sinks: Vec<SinkSummary>,
    /// Latency over all sinks' writes.
    pub latency: LatencyStats,
    /// Stopped by [`Control::stop`] rather than by the source's end or the duration.
    pub interrupted: bool,
    /// Whether the loop's threads ran at real-time priority, or why not.
    pub realtime: Result<(), String>,
}

impl Summary {
    /// Samples lost: never arrived from the device, or dropped for a full queue.
    pub fn lost(&self) -> u64 {
        self.source.lost + self.source.overflow
    }

    /// Samples skipped: unusable input plus samples the tracker skipped (bad time).
    pub fn skipped(&self) -> u64 {
        self.source.malformed + self.tracker.skipped_samples
    }

    /// The one-screen summary printed at the end of `otolith live`.
    pub fn format(&self) -> String {
        let mut out = format!(
            "otolith live: {:.1} s{}\n  samples in {}, tracked {}, lost {} (device {}, queue {}), skipped {} (input {}, time {})\n",
            self.duration_s,
            if self.interrupted { ", stopped by the user" } else { "" },
            self.source.samples,
            self.samples_out,
            self.lost(),
            self.source.lost,
            self.source.overflow,
            self.skipped(),
            self.source.malformed,
            self.tracker.skipped_samples,
        );
        if let Err(why) = &self.realtime {
            out += &format!("  normal priority (real-time refused: {why}); latency may suffer under load\n");
        }
        if self.source.garbage_bytes + self.source.reopened + self.quiet_periods + self.recentres > 0 {
            out += &format!(
                "  garbage bytes {}, reopened {}, quiet periods {}, recentres {}\n",
                self.source.garbage_bytes, self.source.reopened, self.quiet_periods, self.recentres
            );
        }
        out += &format!(
            "  tracker: gaps {}, rejected gyro {}, accel {}, mag {}; mag calibrations {}\n",
            self.tracker.gaps, self.tracker.gyro_rejected, self.tracker.accel_rejected, self.tracker.mag_rejected,
            self.tracker.mag_calibrations
        );
        for sink in &self.sinks {
            out += &format!(
                "  {}: {} written, {} dropped; latency p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs{}{}\n",
                sink.name,
                sink.written,
                sink.dropped,
                sink.latency.p50_us,
                sink.latency.p99_us,
                sink.latency.max_us,
                sink.note.as_ref().map(|n| format!("; {n}")).unwrap_or_default(),
                sink.closed.as_ref().map(|c| format!("; closed: {c}")).unwrap_or_default(),
            );
        }
        out
    }
}

/// The edge: mount, recentre and the output convention.
struct Edge {
    mount: UnitQuaternion<f64>,
    frame: OutputFrame,
    output_from_world: UnitQuaternion<f64>,
}

impl Edge {
    fn head(&self, world_from_sensor: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        self.output_from_world * world_from_head(world_from_sensor, &self.mount)
    }

    fn recentre(&mut self, mode: Recentre, world_from_sensor: &UnitQuaternion<f64>) {
        let head = world_from_head(world_from_sensor, &self.mount);
        self.output_from_world = match mode {
            Recentre::Full => head.inverse(),
            Recentre::Yaw => {
                let forward = head * Vector3::y();
                let forward = if forward.x.abs() + forward.y.abs() > 1e-6 { forward } else { head * Vector3::z() };
                rotation_about_up(-(-forward.x).atan2(forward.y))
            }
        };
    }
}

/// Stops a running source and waits for its thread.
fn stop_source(stop: &std::sync::atomic::AtomicBool, running: source::RunningSource) {
    stop.store(true, Ordering::Relaxed);
    // Unblock a source waiting on a full queue, then let it end.
    while running.receiver.try_recv().is_ok() {}
    drop(running.receiver);
    let _ = running.thread.join();
}

/// Runs the live loop until the source ends, the duration passes or `control.stop()`.
/// Errors are the ones a user can fix before anything runs (bad parameters, a file or a
/// port that cannot be opened).
pub fn run(config: &LiveConfig, control: Arc<Control>) -> Result<Summary, String> {
    let tracker = Tracker::new(config.params.clone()).map_err(|e| e.to_string())?;
    run_with(config, control, tracker).map(|(summary, _)| summary)
}

/// [`run`] with a tracker prepared by the caller (a calibration loaded, a state restored;
/// `config.params` is then unused), given back at the end with what it learned.
pub fn run_with(config: &LiveConfig, control: Arc<Control>, mut tracker: Tracker) -> Result<(Summary, Tracker), String> {
    // Before any thread is started: they inherit the policy.
    let realtime = if config.realtime { crate::realtime::promote_current_thread() } else { Err("not asked for".into()) };
    if let Some(h) = config.predict_s {
        tracker.predict(h).map_err(|e| format!("--predict: {e}"))?;
    }
    let blocking = !config.source.is_realtime();
    // The source first: a source that cannot be opened (no headset, no such file) is then
    // the one line the user sees, with no sink's output file created (an existing one
    // emptied) and no page announced for nothing.
    let source_stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let running = source::start(&config.source, &config.source_options, config.overwrite, source_stop.clone())?;
    // The file sinks last, so that a network sink that cannot start (a port in use) leaves
    // no sink's file created or emptied (`--record-raw` is the source's, opened with it; a
    // second file sink that fails leaves the first one's file); the sinks keep the user's
    // order in the summary.
    let mut sinks: Vec<Option<Sink>> = config.sinks.iter().map(|_| None).collect();
    let (files, others): (Vec<usize>, Vec<usize>) = (0..config.sinks.len()).partition(|&i| config.sinks[i].is_file());
    for i in others.into_iter().chain(files) {
        match Sink::start(&config.sinks[i], control.clone(), blocking, config.overwrite) {
            Ok(sink) => sinks[i] = Some(sink),
            Err(error) => {
                // The sinks already started end as they would at the end of a run.
                for sink in sinks.into_iter().flatten() {
                    sink.finish();
                }
                stop_source(&source_stop, running);
                return Err(error);
            }
        }
    }
    let mut sinks: Vec<Sink> = sinks.into_iter().flatten().collect();
    let start = Instant::now();
    // A duration too long for `Instant` (1e300 s) is no deadline: it would never come.
    let deadline = config
        .duration_s
        .and_then(|d| Duration::try_from_secs_f64(d.max(0.0)).ok())
        .and_then(|d| start.checked_add(d));
    let mut edge = Edge { mount: config.mount, frame: config.frame, output_from_world: UnitQuaternion::identity() };
    let (mut samples_out, mut quiet_periods, mut recentres) = (0u64, 0u64, 0u64);
    let mut last_arrival = start;
    let mut quiet = false;
    let mut interrupted = false;
    // An interval too long for `Instant` is no periodic save (the one at the end remains).
    let calibration_every = config.calibration_every_s.and_then(|s| Duration::try_from_secs_f64(s.max(0.001)).ok());
    let mut next_calibration = calibration_every.and_then(|every| start.checked_add(every));
    loop {
        if control.stop.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        let now = Instant::now();
        if deadline.is_some_and(|d| now >= d) {
            break;
        }
        if let (Some(at), Some(every)) = (next_calibration, calibration_every) {
            // A few allocations every few seconds; never waits for the saver.
            if now >= at {
                if let Ok(mut slot) = control.calibration.try_lock() {
                    *slot = Some(tracker.calibration());
                    next_calibration = now.checked_add(every);
                }
            }
        }
        let wait = deadline.map_or(source::POLL, |d| (d - now).min(source::POLL));
        let arrival = match running.receiver.recv_timeout(wait) {
            Ok(arrival) => arrival,
            Err(RecvTimeoutError::Timeout) => {
                let silent = last_arrival.elapsed().as_secs_f64();
                if !quiet && silent >= config.quiet_after_s {
                    quiet = true;
                    quiet_periods += 1;
                    crate::message(&format!("source quiet for {silent:.1} s; waiting"));
                }
                if control.recentre.swap(false, Ordering::Relaxed) {
                    if let Some(q) = tracker.orientation() {
                        edge.recentre(config.recentre, &q);
                        recentres += 1;
                    }
                }
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        };
        if quiet {
            quiet = false;
            crate::message(&format!("source back after {:.1} s", last_arrival.elapsed().as_secs_f64()));
        }
        last_arrival = arrival.at;
        let mut sample = arrival.sample;
        if sample.t_s.is_nan() {
            sample.t_s = (arrival.at - start).as_secs_f64();
        }
        let output = tracker.update(&sample);
        samples_out += 1;
        if control.recentre.swap(false, Ordering::Relaxed) {
            edge.recentre(config.recentre, &output.world_from_sensor);
            recentres += 1;
        }
        let head = edge.head(&output.world_from_sensor);
        let predicted = config.predict_s.and_then(|h| tracker.predict(h).ok()).map(|p| edge.head(&p.world_from_sensor));
        let position_world = output.position.map(|p| edge.output_from_world * p);
        let pose = Pose {
            t_s: sample.t_s,
            arrival: arrival.at,
            frame: edge.frame,
            quaternion: edge.frame.quaternion(&head),
            predicted: predicted.map(|p| edge.frame.quaternion(&p)),
            position: position_world.map(|p| edge.frame.position(&p)),
            opentrack_angles_deg: opentrack_angles_deg(predicted.as_ref().unwrap_or(&head)),
            opentrack_position_cm: position_world.map_or([0.0; 3], |p| opentrack_position_cm(&p)),
            diagnostics: output.diagnostics,
            mag_calibrations: tracker.state().counts.mag_calibrations,
        };
        for sink in &mut sinks {
            sink.offer(&pose);
        }
    }
    let source_stats = running.stats.clone();
    stop_source(&source_stop, running);
    let reports: Vec<SinkReport> = sinks.into_iter().map(Sink::finish).collect();
    let mut all = Latencies::default();
    for report in &reports {
        all.extend(&report.latencies);
    }
    let summary = Summary {
        duration_s: start.elapsed().as_secs_f64(),
        source: source_stats.snapshot(),
        tracker: tracker.state().counts,
        samples_out,
        quiet_periods,
        recentres,
        sinks: reports
            .into_iter()
            .map(|r| SinkSummary {
                latency: r.latencies.stats(),
                name: r.name,
                written: r.written,
                dropped: r.dropped,
                closed: r.closed,
                note: r.note,
            })
            .collect(),
        latency: all.stats(),
        interrupted,
        realtime,
    };
    Ok((summary, tracker))
}
