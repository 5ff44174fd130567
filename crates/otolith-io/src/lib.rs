//! # otolith-io — devices, packet parsers, sources, sinks and the live loop
//!
//! Parsers are pure functions over bytes ([`rift`], [`text_line`], [`freepie`]) so that
//! they are tested and fuzzed without hardware. Sources ([`source`]) and sinks ([`sink`])
//! each run on their own thread; the live loop ([`live`]) owns the tracker and never waits
//! for a sink. Conversions to other conventions happen only at the output edge
//! ([`output_frame`]). Everything runs in Rust: the Python CLI only starts it.
//!
//! Bad input is counted and the first few cases explained on stderr; nothing in a stream
//! stops the loop.

pub mod freepie;
pub mod latency;
pub mod live;
pub mod output_file;
pub mod output_frame;
pub mod pose;
pub mod realtime;
pub mod rift;
pub mod sink;
pub mod source;
pub mod spec;
pub mod text_line;

pub use live::{run, run_with, LiveConfig, Recentre, Summary};
pub use spec::{Pace, SinkSpec, SourceSpec};

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Requests to a running loop, from other threads (Ctrl-C, SIGUSR1, a key, the page).
#[derive(Debug, Default)]
pub struct Control {
    /// Set to stop the loop.
    pub stop: AtomicBool,
    /// Set to recentre at the next sample (shared with the SIGUSR1 handler).
    pub recentre: Arc<AtomicBool>,
    /// The tracker's calibration, put here by the loop every
    /// [`LiveConfig::calibration_every_s`](live::LiveConfig) (never waiting for the lock), taken
    /// by whoever saves it.
    pub calibration: std::sync::Mutex<Option<otolith::device_calibration::DeviceCalibration>>,
}

impl Control {
    /// A control with nothing requested.
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    /// Asks the loop to stop.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// Asks the loop to recentre.
    pub fn request_recentre(&self) {
        self.recentre.store(true, Ordering::Relaxed);
    }

    /// The latest calibration snapshot of the loop, if one came since the last call.
    pub fn take_calibration(&self) -> Option<otolith::device_calibration::DeviceCalibration> {
        self.calibration.lock().ok().and_then(|mut slot| slot.take())
    }

    /// Recentres on SIGUSR1 while the returned guard lives.
    pub fn recentre_on_sigusr1(&self) -> std::io::Result<SignalGuard> {
        let id = signal_hook::flag::register(signal_hook::consts::SIGUSR1, self.recentre.clone())?;
        Ok(SignalGuard(id))
    }

    /// Recentres on each line typed on the terminal (Enter), when stdin is one. The reading
    /// thread ends with the process.
    pub fn recentre_on_enter(self: &Arc<Self>) -> bool {
        use std::io::{BufRead, IsTerminal};
        if !std::io::stdin().is_terminal() {
            return false;
        }
        let control = Arc::downgrade(self);
        std::thread::Builder::new()
            .name("otolith-keys".into())
            .spawn(move || {
                for line in std::io::stdin().lock().lines() {
                    match (line, control.upgrade()) {
                        (Ok(_), Some(control)) => control.request_recentre(),
                        _ => return,
                    }
                }
            })
            .is_ok()
    }
}

/// Unregisters a signal handler when dropped.
pub struct SignalGuard(signal_hook::SigId);

impl Drop for SignalGuard {
    fn drop(&mut self) {
        signal_hook::low_level::unregister(self.0);
    }
}

/// One line on stderr, prefixed `otolith live:`.
pub fn message(text: &str) {
    eprintln!("otolith live: {text}");
}

/// Devices a user can pass to `--source`: Rift headsets and serial ports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Device {
    /// What it is.
    pub description: String,
    /// What to pass to `--source`.
    pub source: String,
}

/// The Rift headsets and serial ports found, and the errors of listing them.
pub fn list_devices() -> (Vec<Device>, Vec<String>) {
    let mut devices = Vec::new();
    let mut errors = Vec::new();
    match source::list_rifts() {
        Ok(rifts) => devices.extend(rifts.into_iter().map(|r| Device {
            description: format!("{} at {}{}", r.model.name(), r.path, r.serial.map(|s| format!(" (serial {s})")).unwrap_or_default()),
            source: "rift".into(),
        })),
        Err(e) => errors.push(e),
    }
    match serialport::available_ports() {
        Ok(ports) => devices.extend(ports.into_iter().map(|p| Device {
            description: match p.port_type {
                serialport::SerialPortType::UsbPort(usb) => format!(
                    "serial port {} (USB {:04x}:{:04x}{})",
                    p.port_name,
                    usb.vid,
                    usb.pid,
                    usb.product.map(|s| format!(" {s}")).unwrap_or_default()
                ),
                _ => format!("serial port {}", p.port_name),
            },
            source: format!("serial:{}", p.port_name),
        })),
        Err(e) => errors.push(format!("serial ports: {e}")),
    }
    (devices, errors)
}
