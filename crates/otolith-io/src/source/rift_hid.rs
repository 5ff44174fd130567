//! `rift`: the first Oculus Rift DK1 or DK2 found, through hidapi (hidraw on Linux, which
//! needs a udev rule such as `SUBSYSTEM=="hidraw", ATTRS{idVendor}=="2833", MODE="0666"`).
//!
//! The headset streams only while kept alive: the keep-alive feature report is resent
//! every [`KEEP_ALIVE_RESEND_S`] s, well before its 10 s interval lapses. A read error
//! (unplugged) closes the device; it is looked for again every half second and, when it
//! returns, the clock is resynchronised and tracking goes on with the same state.

use super::{Feed, RiftFeed, SourceOptions, POLL, REOPEN_INTERVAL};
use crate::rift::{keep_alive_report, RiftModel, KEEP_ALIVE_INTERVAL_MS, KEEP_ALIVE_RESEND_S, OCULUS_VENDOR_ID};
use hidapi::{HidApi, HidDevice};
use std::io::Write;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A headset found on the bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RiftInfo {
    /// DK1 or DK2.
    pub model: RiftModel,
    /// The hidraw path.
    pub path: String,
    /// The serial number, if readable.
    pub serial: Option<String>,
}

/// The Rift headsets hidapi sees; an error when hidapi cannot start.
pub fn list_rifts() -> Result<Vec<RiftInfo>, String> {
    let api = HidApi::new().map_err(|e| format!("hidapi: {e}"))?;
    Ok(api
        .device_list()
        .filter(|d| d.vendor_id() == OCULUS_VENDOR_ID)
        .filter_map(|d| {
            Some(RiftInfo {
                model: RiftModel::from_product_id(d.product_id())?,
                path: d.path().to_string_lossy().into_owned(),
                serial: d.serial_number().map(str::to_owned),
            })
        })
        .collect())
}

fn open(api: &mut HidApi) -> Option<(HidDevice, RiftModel)> {
    let _ = api.refresh_devices();
    api.device_list().find_map(|d| {
        if d.vendor_id() != OCULUS_VENDOR_ID {
            return None;
        }
        let model = RiftModel::from_product_id(d.product_id())?;
        d.open_device(api).ok().map(|device| (device, model))
    })
}

pub(super) fn start(options: SourceOptions, overwrite: bool, feed: Feed) -> Result<JoinHandle<()>, String> {
    let mut api = HidApi::new().map_err(|e| format!("rift: hidapi: {e}"))?;
    let mut device = Some(open(&mut api).ok_or(
        "rift: no Oculus Rift DK1/DK2 found (plugged in? on Linux hidraw needs a udev rule: see docs/live.md; `otolith devices` lists what is seen)",
    )?);
    let mut record = match &options.record_raw {
        Some(path) => Some(std::io::BufWriter::new(
            crate::output_file::create(path, overwrite, "--record-raw")?,
        )),
        None => None,
    };
    Ok(std::thread::Builder::new()
        .name("otolith-rift".into())
        .spawn(move || {
            let mut rift = RiftFeed::new();
            let mut buffer = [0u8; 64];
            let mut command_id: u16 = 0;
            let mut next_keep_alive = Instant::now();
            while !feed.stopping() {
                let Some((hid, model)) = device.as_ref() else {
                    std::thread::sleep(REOPEN_INTERVAL);
                    device = open(&mut api);
                    if device.is_some() {
                        feed.say("headset back; tracking goes on");
                        feed.count(&feed.stats.reopened, 1);
                        rift.resync();
                        next_keep_alive = Instant::now();
                    }
                    continue;
                };
                if Instant::now() >= next_keep_alive {
                    command_id = command_id.wrapping_add(1);
                    if let Err(e) = hid.send_feature_report(&keep_alive_report(*model, command_id, KEEP_ALIVE_INTERVAL_MS)) {
                        feed.say(&format!("keep-alive failed: {e}"));
                    }
                    next_keep_alive = Instant::now() + Duration::from_secs_f64(KEEP_ALIVE_RESEND_S);
                }
                match hid.read_timeout(&mut buffer, POLL.as_millis() as i32) {
                    Ok(0) => {}
                    Ok(n) => {
                        let bytes = &buffer[..n];
                        if let Some(out) = record.as_mut() {
                            // The dump holds reports at their documented length.
                            let len = RiftModel::from_report_id(bytes[0]).map_or(n, |m| m.report_len().min(n));
                            let _ = out.write_all(&bytes[..len]);
                        }
                        if !rift.report(&feed, bytes, |_| true) {
                            break;
                        }
                    }
                    Err(e) => {
                        feed.say(&format!("{e}; unplugged? waiting for it to return"));
                        device = None;
                    }
                }
            }
            if let Some(mut out) = record {
                let _ = out.flush();
            }
        })
        .expect("spawning a source thread"))
}
