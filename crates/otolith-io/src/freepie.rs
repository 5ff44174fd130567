//! FreePIE's Android IMU datagrams (what phone apps send to opentrack, UDP 5555).
//!
//! Packed (FreePIE `UdpSenderTask.java`, opentrack `tracker-freepie-udp`): u8 requested
//! flags, u8 actual flags (0x01 raw sensors, 0x02 orientation), then little-endian f32:
//! with raw sensors acc[3] m/s², gyr[3] rad/s, mag[3] µT (Android's axes), then
//! orientation[3] rad when flagged. Only the raw sensors are used: otolith does its own
//! fusion. The datagram has no timestamp; the caller stamps arrival time.

use otolith::{Sample, Vector3};

/// Flag: the datagram carries raw sensor values.
pub const FLAG_RAW: u8 = 0x01;
/// Flag: the datagram carries the phone's own orientation.
pub const FLAG_ORIENTATION: u8 = 0x02;
/// Default UDP port of FreePIE's sender.
pub const DEFAULT_PORT: u16 = 5555;

/// Why a datagram was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DatagramError {
    /// Fewer bytes than its flags promise.
    Truncated {
        /// Bytes received.
        len: usize,
        /// Bytes the flags need.
        needed: usize,
    },
    /// More bytes than its flags promise (not a FreePIE datagram).
    Oversized(usize),
    /// No raw sensor values (orientation only): nothing to track.
    NoRawSensors,
    /// A value is not finite.
    NotFinite,
}

impl std::fmt::Display for DatagramError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Truncated { len, needed } => write!(f, "truncated FreePIE datagram: {len} bytes of {needed}"),
            Self::Oversized(len) => write!(f, "oversized FreePIE datagram: {len} bytes"),
            Self::NoRawSensors => write!(f, "FreePIE datagram without raw sensors (enable them in the app)"),
            Self::NotFinite => write!(f, "FreePIE datagram with a non-finite value"),
        }
    }
}

/// Decodes one datagram into a sample with time NaN (stamp it on arrival).
pub fn parse_datagram(bytes: &[u8]) -> Result<Sample, DatagramError> {
    let flags = *bytes.get(1).ok_or(DatagramError::Truncated { len: bytes.len(), needed: 2 })?;
    let values = 9 * usize::from(flags & FLAG_RAW != 0) + 3 * usize::from(flags & FLAG_ORIENTATION != 0);
    let needed = 2 + 4 * values;
    if bytes.len() < needed {
        return Err(DatagramError::Truncated { len: bytes.len(), needed });
    }
    if bytes.len() > needed {
        return Err(DatagramError::Oversized(bytes.len()));
    }
    if flags & FLAG_RAW == 0 {
        return Err(DatagramError::NoRawSensors);
    }
    let f = |i: usize| f64::from(f32::from_le_bytes(bytes[2 + 4 * i..6 + 4 * i].try_into().expect("4 bytes")));
    let v = |i: usize| Vector3::new(f(i), f(i + 1), f(i + 2));
    let (accel, gyro, mag) = (v(0), v(3), v(6));
    if !(accel.iter().chain(gyro.iter()).chain(mag.iter()).all(|x| x.is_finite())) {
        return Err(DatagramError::NotFinite);
    }
    Ok(Sample::new(f64::NAN, gyro, accel).with_mag(mag))
}

/// Writes a datagram with raw sensors (and optionally an orientation), for tests and tools.
pub fn encode_datagram(gyro: [f32; 3], accel: [f32; 3], mag: [f32; 3], orientation: Option<[f32; 3]>) -> Vec<u8> {
    let flags = FLAG_RAW | if orientation.is_some() { FLAG_ORIENTATION } else { 0 };
    let mut out = vec![flags, flags];
    for value in accel.iter().chain(&gyro).chain(&mag).chain(orientation.iter().flatten()) {
        out.extend_from_slice(&value.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bad_lengths() {
        let bytes = encode_datagram([0.1, 0.2, 0.3], [0.0, 0.0, 9.8], [20.0, 0.0, -40.0], Some([1.0, 2.0, 3.0]));
        let s = parse_datagram(&bytes).unwrap();
        assert!((s.gyro.y - 0.2).abs() < 1e-6 && (s.accel.z - 9.8).abs() < 1e-5);
        assert!(matches!(parse_datagram(&bytes[..20]), Err(DatagramError::Truncated { .. })));
        assert!(matches!(parse_datagram(&[0x02, 0x02, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]), Err(DatagramError::NoRawSensors)));
        assert!(parse_datagram(&[]).is_err());
    }
}
