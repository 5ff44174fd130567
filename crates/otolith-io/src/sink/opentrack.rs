//! `opentrack:[HOST:]PORT[@RATE]`: opentrack's "UDP over network" datagram — 48 bytes, six
//! little-endian doubles x, y, z (cm), yaw, pitch, roll (degrees), in opentrack's axis
//! conventions ([`crate::output_frame::opentrack_angles_deg`]). The SteamVR drivers that
//! read the same struct work unchanged. UDP has no consumer to lose: send errors (nobody
//! listening yet) are counted, never fatal.

use super::{drain, SinkReport};
use crate::pose::Pose;
use std::net::{SocketAddr, UdpSocket};
use std::sync::mpsc::Receiver;
use std::thread::JoinHandle;

/// Bytes of one datagram.
pub const DATAGRAM_LEN: usize = 48;

/// The datagram of one pose.
pub fn datagram(pose: &Pose) -> [u8; DATAGRAM_LEN] {
    let mut out = [0u8; DATAGRAM_LEN];
    let values = pose.opentrack_position_cm.iter().chain(&pose.opentrack_angles_deg);
    for (i, v) in values.enumerate() {
        out[8 * i..8 * i + 8].copy_from_slice(&v.to_le_bytes());
    }
    out
}

/// Reads a datagram back: `[x, y, z, yaw, pitch, roll]`.
pub fn decode_datagram(bytes: &[u8]) -> Option<[f64; 6]> {
    if bytes.len() != DATAGRAM_LEN {
        return None;
    }
    Some(std::array::from_fn(|i| f64::from_le_bytes(bytes[8 * i..8 * i + 8].try_into().expect("8 bytes"))))
}

pub(super) fn start(address: SocketAddr, receiver: Receiver<Pose>, name: String) -> Result<JoinHandle<SinkReport>, String> {
    let local: SocketAddr = if address.is_ipv6() { "[::]:0" } else { "0.0.0.0:0" }.parse().expect("address");
    let socket = UdpSocket::bind(local).map_err(|e| format!("{name}: {e}"))?;
    Ok(std::thread::Builder::new()
        .name("otolith-opentrack".into())
        .spawn(move || {
            let mut report = SinkReport { name, ..SinkReport::default() };
            let mut batch = Vec::new();
            let mut errors = 0u64;
            while drain(&receiver, &mut batch) {
                // opentrack keeps only the newest datagram: when several are queued, send the newest.
                let Some(pose) = batch.last() else { continue };
                match socket.send_to(&datagram(pose), address) {
                    Ok(_) => {
                        report.written += 1;
                        report.latencies.record(pose.arrival.elapsed());
                    }
                    Err(_) => errors += 1,
                }
            }
            if errors > 0 {
                report.note = Some(format!("{errors} send errors"));
            }
            report
        })
        .expect("spawning a sink thread"))
}
