//! Oculus Rift DK1 / DK2 tracker reports: pure functions over bytes.
//!
//! Layout (shared/protocols.md; OpenHMD `packet.c`, LibOVR 0.2 `OVR_SensorImpl.cpp`):
//! DK1 input report 0x01, 62 bytes (64 from some stacks): count, u16 ms timestamp, command
//! id, i16 temperature ×0.01 °C, three 16-byte samples (accel then gyro, each three 21-bit
//! integers packed big-end first), i16 mag ×1e-4 gauss. DK2 input report 0x0B, 64 bytes:
//! command id, samples in report, u16 running sample count, temperature, u32 µs timestamp,
//! two samples, mag, camera-sync fields. Scales: accel 1e-4 m/s², gyro 1e-4 rad/s,
//! mag 1e-4 gauss = 0.01 µT.
//!
//! Time model: samples are `SAMPLE_PERIOD_S` (1 ms) apart and the report's timestamp is
//! the time of its **last** carried sample. The 16-bit (DK1) and 32-bit (DK2) device clocks
//! are unwrapped by [`RiftDecoder`], which also counts the samples that never arrived:
//! those a report says it could not carry (count above what it holds) and those of whole
//! reports missed (a jump of the timestamp or of the DK2's running sample count).

use otolith::{Sample, Vector3};

/// USB vendor id of Oculus VR.
pub const OCULUS_VENDOR_ID: u16 = 0x2833;
/// USB product id of the DK1 tracker.
pub const DK1_PRODUCT_ID: u16 = 0x0001;
/// USB product id of the DK2 tracker.
pub const DK2_PRODUCT_ID: u16 = 0x0021;
/// Report id of a DK1 tracker report.
pub const DK1_REPORT_ID: u8 = 0x01;
/// Report id of a DK2 tracker report.
pub const DK2_REPORT_ID: u8 = 0x0B;
/// Length of a DK1 report as hidraw delivers it.
pub const DK1_REPORT_LEN: usize = 62;
/// Length of a DK2 report.
pub const DK2_REPORT_LEN: usize = 64;
/// Time between two samples of either headset, s (1000 Hz).
pub const SAMPLE_PERIOD_S: f64 = 1e-3;
/// Accelerometer scale, m/s² per count.
pub const ACCEL_SCALE_MPS2: f64 = 1e-4;
/// Gyro scale, rad/s per count.
pub const GYRO_SCALE_RAD_S: f64 = 1e-4;
/// Magnetometer scale, µT per count (1e-4 gauss).
pub const MAG_SCALE_UT: f64 = 0.01;
/// Temperature scale, °C per count.
pub const TEMPERATURE_SCALE_C: f64 = 0.01;
/// Interval the headset is asked to stay alive for, ms (LibOVR's value).
pub const KEEP_ALIVE_INTERVAL_MS: u16 = 10_000;
/// How often the keep-alive is resent, s: well before it lapses.
pub const KEEP_ALIVE_RESEND_S: f64 = 3.0;

/// Which headset a report comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RiftModel {
    /// DK1: 16-bit ms clock, up to 3 samples per report.
    Dk1,
    /// DK2: 32-bit µs clock, up to 2 samples per report.
    Dk2,
}

impl RiftModel {
    /// The model whose report starts with `report_id`.
    pub fn from_report_id(report_id: u8) -> Option<Self> {
        match report_id {
            DK1_REPORT_ID => Some(Self::Dk1),
            DK2_REPORT_ID => Some(Self::Dk2),
            _ => None,
        }
    }

    /// The model of a USB product id.
    pub fn from_product_id(product_id: u16) -> Option<Self> {
        match product_id {
            DK1_PRODUCT_ID => Some(Self::Dk1),
            DK2_PRODUCT_ID => Some(Self::Dk2),
            _ => None,
        }
    }

    /// Report length as written to a `rift-dump` file.
    pub fn report_len(self) -> usize {
        match self {
            Self::Dk1 => DK1_REPORT_LEN,
            Self::Dk2 => DK2_REPORT_LEN,
        }
    }

    /// Samples one report can carry.
    pub fn max_samples(self) -> usize {
        match self {
            Self::Dk1 => 3,
            Self::Dk2 => 2,
        }
    }

    /// Seconds per timestamp tick.
    fn tick_s(self) -> f64 {
        match self {
            Self::Dk1 => 1e-3,
            Self::Dk2 => 1e-6,
        }
    }

    /// Modulus of the timestamp counter.
    fn timestamp_modulus(self) -> u64 {
        match self {
            Self::Dk1 => 1 << 16,
            Self::Dk2 => 1 << 32,
        }
    }

    /// Name for messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Dk1 => "Rift DK1",
            Self::Dk2 => "Rift DK2",
        }
    }
}

/// One raw sample of a report, in device counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawSample {
    /// Accelerometer, counts of [`ACCEL_SCALE_MPS2`].
    pub accel: [i32; 3],
    /// Gyro, counts of [`GYRO_SCALE_RAD_S`].
    pub gyro: [i32; 3],
}

/// One decoded report, still in device counts and device time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RiftReport {
    /// Which headset.
    pub model: RiftModel,
    /// Samples the report says were taken since the last one (DK1's count; the DK2's
    /// samples-in-report field).
    pub sample_count: u8,
    /// The DK2's running sample count (`None` on the DK1).
    pub running_sample_count: Option<u16>,
    /// Device timestamp, ms (DK1) or µs (DK2), wrapping.
    pub timestamp: u32,
    /// Temperature, counts of [`TEMPERATURE_SCALE_C`].
    pub temperature: i16,
    /// The carried samples (`carried` of them are valid).
    pub samples: [RawSample; 3],
    /// How many of `samples` the report carries.
    pub carried: usize,
    /// Magnetometer, counts of [`MAG_SCALE_UT`].
    pub mag: [i16; 3],
}

/// Why a report could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReportError {
    /// Empty input.
    Empty,
    /// The first byte is not a tracker report id.
    UnknownReportId(u8),
    /// Shorter than the model's report.
    Truncated {
        /// Bytes given.
        len: usize,
        /// Bytes needed.
        needed: usize,
    },
    /// Longer than any stack delivers (64 bytes).
    Oversized(usize),
}

impl std::fmt::Display for ReportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Empty => write!(f, "empty report"),
            Self::UnknownReportId(id) => write!(f, "unknown report id 0x{id:02x}"),
            Self::Truncated { len, needed } => write!(f, "truncated report: {len} bytes of {needed}"),
            Self::Oversized(len) => write!(f, "oversized report: {len} bytes"),
        }
    }
}

fn u16_le(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn i16_le(b: &[u8], at: usize) -> i16 {
    i16::from_le_bytes([b[at], b[at + 1]])
}

fn sign_extend_21(v: u32) -> i32 {
    ((v << 11) as i32) >> 11
}

/// Unpacks three 21-bit two's-complement integers from 8 bytes, most significant bit first.
pub fn unpack_vector(b: &[u8; 8]) -> [i32; 3] {
    let b: [u32; 8] = b.map(u32::from);
    let x = (b[0] << 13) | (b[1] << 5) | (b[2] >> 3);
    let y = ((b[2] & 0x07) << 18) | (b[3] << 10) | (b[4] << 2) | (b[5] >> 6);
    let z = ((b[5] & 0x3F) << 15) | (b[6] << 7) | (b[7] >> 1);
    [sign_extend_21(x), sign_extend_21(y), sign_extend_21(z)]
}

/// Packs three integers (clamped to 21 bits) as [`unpack_vector`] reads them.
pub fn pack_vector(v: [i32; 3]) -> [u8; 8] {
    let limit = (1 << 20) - 1;
    let [x, y, z] = v.map(|c| (c.clamp(-limit - 1, limit) as u32) & 0x1F_FFFF);
    [
        (x >> 13) as u8,
        (x >> 5) as u8,
        (((x & 0x1F) << 3) | (y >> 18)) as u8,
        (y >> 10) as u8,
        (y >> 2) as u8,
        (((y & 0x03) << 6) | (z >> 15)) as u8,
        (z >> 7) as u8,
        ((z & 0x7F) << 1) as u8,
    ]
}

fn sample_at(b: &[u8], at: usize) -> RawSample {
    let block = |o: usize| -> [u8; 8] { b[o..o + 8].try_into().expect("8 bytes") };
    RawSample { accel: unpack_vector(&block(at)), gyro: unpack_vector(&block(at + 8)) }
}

/// Decodes one input report (report id first). Pure; never panics.
pub fn parse_report(bytes: &[u8]) -> Result<RiftReport, ReportError> {
    let &id = bytes.first().ok_or(ReportError::Empty)?;
    let model = RiftModel::from_report_id(id).ok_or(ReportError::UnknownReportId(id))?;
    let needed = model.report_len();
    if bytes.len() < needed {
        return Err(ReportError::Truncated { len: bytes.len(), needed });
    }
    if bytes.len() > DK2_REPORT_LEN {
        return Err(ReportError::Oversized(bytes.len()));
    }
    let b = bytes;
    let mut samples = [RawSample::default(); 3];
    Ok(match model {
        RiftModel::Dk1 => {
            let sample_count = b[1];
            let carried = usize::from(sample_count).min(3);
            for (i, sample) in samples.iter_mut().enumerate().take(carried) {
                *sample = sample_at(b, 8 + 16 * i);
            }
            RiftReport {
                model,
                sample_count,
                running_sample_count: None,
                timestamp: u32::from(u16_le(b, 2)),
                temperature: i16_le(b, 6),
                samples,
                carried,
                mag: [i16_le(b, 56), i16_le(b, 58), i16_le(b, 60)],
            }
        }
        RiftModel::Dk2 => {
            let sample_count = b[3];
            let carried = usize::from(sample_count).min(2);
            for (i, sample) in samples.iter_mut().enumerate().take(carried) {
                *sample = sample_at(b, 12 + 16 * i);
            }
            RiftReport {
                model,
                sample_count,
                running_sample_count: Some(u16_le(b, 4)),
                timestamp: u32::from_le_bytes([b[8], b[9], b[10], b[11]]),
                temperature: i16_le(b, 6),
                samples,
                carried,
                mag: [i16_le(b, 44), i16_le(b, 46), i16_le(b, 48)],
            }
        }
    })
}

/// Writes a report in the layout [`parse_report`] reads (for captures, simulated dumps
/// and tests). Samples beyond the model's capacity are not written; `sample_count` is
/// written as given (a count above what is carried says samples were missed).
pub fn encode_report(report: &RiftReport) -> Vec<u8> {
    let model = report.model;
    let mut b = vec![0u8; model.report_len()];
    b[0] = match model {
        RiftModel::Dk1 => DK1_REPORT_ID,
        RiftModel::Dk2 => DK2_REPORT_ID,
    };
    let (first_sample, mag_at) = match model {
        RiftModel::Dk1 => {
            b[1] = report.sample_count;
            b[2..4].copy_from_slice(&(report.timestamp as u16).to_le_bytes());
            (8, 56)
        }
        RiftModel::Dk2 => {
            b[3] = report.sample_count;
            b[4..6].copy_from_slice(&report.running_sample_count.unwrap_or(0).to_le_bytes());
            b[8..12].copy_from_slice(&report.timestamp.to_le_bytes());
            (12, 44)
        }
    };
    b[6..8].copy_from_slice(&report.temperature.to_le_bytes());
    for (i, sample) in report.samples.iter().enumerate().take(report.carried.min(model.max_samples())) {
        let at = first_sample + 16 * i;
        b[at..at + 8].copy_from_slice(&pack_vector(sample.accel));
        b[at + 8..at + 16].copy_from_slice(&pack_vector(sample.gyro));
    }
    for (i, m) in report.mag.iter().enumerate() {
        b[mag_at + 2 * i..mag_at + 2 * i + 2].copy_from_slice(&m.to_le_bytes());
    }
    b
}

/// The feature report that keeps a headset streaming for `interval_ms`.
pub fn keep_alive_report(model: RiftModel, command_id: u16, interval_ms: u16) -> Vec<u8> {
    let [c0, c1] = command_id.to_le_bytes();
    let [i0, i1] = interval_ms.to_le_bytes();
    match model {
        RiftModel::Dk1 => vec![0x08, c0, c1, i0, i1],
        RiftModel::Dk2 => vec![0x11, c0, c1, DK2_REPORT_ID, i0, i1],
    }
}

/// Counts kept by the decoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderCounts {
    /// Reports decoded.
    pub reports: u64,
    /// Samples produced.
    pub samples: u64,
    /// Samples that the headset took but that never arrived.
    pub missed_samples: u64,
}

/// Turns a stream of reports into timed samples: unwraps the device clock, spreads the
/// carried samples 1 ms apart ending at the report's timestamp, and counts missed samples.
#[derive(Debug, Clone, Default)]
pub struct RiftDecoder {
    last: Option<(RiftModel, u64, Option<u16>)>,
    wraps: u64,
    /// Counts so far.
    pub counts: DecoderCounts,
}

impl RiftDecoder {
    /// A decoder that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the clock (the device was reopened; its clock restarted), keeps the counts.
    pub fn resync(&mut self) {
        self.last = None;
    }

    /// Decodes `report` into `out` (cleared first; at most 3 samples) and returns how many
    /// samples were missed before it.
    pub fn decode(&mut self, report: &RiftReport, out: &mut Vec<Sample>) -> u64 {
        out.clear();
        let model = report.model;
        let modulus = model.timestamp_modulus();
        let raw = u64::from(report.timestamp) % modulus;
        let carried = report.carried as u64;
        let (ticks, since_last) = match self.last {
            Some((last_model, last_ticks, last_running)) if last_model == model => {
                let last_raw = last_ticks % modulus;
                if raw < last_raw {
                    self.wraps += 1;
                }
                let ticks = self.wraps * modulus + raw;
                // Samples taken since the last report: from the running count when the
                // device has one, else from the clock.
                let by_clock = ((ticks - last_ticks) as f64 * model.tick_s() / SAMPLE_PERIOD_S).round() as u64;
                let since = match (report.running_sample_count, last_running) {
                    (Some(now), Some(before)) => u64::from(now.wrapping_sub(before)),
                    _ => by_clock,
                };
                (ticks, since.max(u64::from(report.sample_count)))
            }
            _ => {
                self.wraps = 0;
                (raw, u64::from(report.sample_count))
            }
        };
        self.last = Some((model, ticks, report.running_sample_count));
        let missed = since_last.saturating_sub(carried);
        let t_last_s = ticks as f64 * model.tick_s();
        let temperature_c = f64::from(report.temperature) * TEMPERATURE_SCALE_C;
        let mag = Vector3::from(report.mag.map(|m| f64::from(m) * MAG_SCALE_UT));
        for (i, raw) in report.samples.iter().enumerate().take(report.carried) {
            let t_s = t_last_s - (carried - 1 - i as u64) as f64 * SAMPLE_PERIOD_S;
            let mut sample = Sample::new(
                t_s,
                Vector3::from(raw.gyro.map(|g| f64::from(g) * GYRO_SCALE_RAD_S)),
                Vector3::from(raw.accel.map(|a| f64::from(a) * ACCEL_SCALE_MPS2)),
            )
            .with_temperature_c(temperature_c);
            // One magnetometer reading per report: given with its last sample.
            if i + 1 == report.carried {
                sample = sample.with_mag(mag);
            }
            out.push(sample);
        }
        self.counts.reports += 1;
        self.counts.samples += carried;
        self.counts.missed_samples += missed;
        missed
    }
}

/// Splits a `rift-dump` byte stream into reports, recognised by their report id; bytes
/// that do not start a report are skipped one at a time and counted. Linear in the input
/// (a read offset, compacted as it goes), so a whole capture can be pushed at once.
#[derive(Debug, Clone, Default)]
pub struct DumpSplitter {
    buffer: Vec<u8>,
    start: usize,
    /// Bytes skipped because they did not start a known report.
    pub garbage_bytes: u64,
}

impl DumpSplitter {
    /// A splitter with an empty buffer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds bytes read from the dump.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start * 2 >= self.buffer.len() {
            self.buffer.drain(..self.start);
            self.start = 0;
        }
        self.buffer.extend_from_slice(bytes);
    }

    /// The next whole report, if the buffer holds one.
    pub fn next_report(&mut self) -> Option<&[u8]> {
        loop {
            let &id = self.buffer.get(self.start)?;
            match RiftModel::from_report_id(id) {
                Some(model) => {
                    let len = model.report_len();
                    if self.buffer.len() - self.start < len {
                        return None;
                    }
                    self.start += len;
                    return Some(&self.buffer[self.start - len..self.start]);
                }
                None => {
                    self.start += 1;
                    self.garbage_bytes += 1;
                }
            }
        }
    }

    /// Bytes left over at the end of the stream (a truncated last report).
    pub fn remainder(&self) -> usize {
        self.buffer.len() - self.start
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vectors_round_trip_at_the_21_bit_limits() {
        for v in [[0, 1, -1], [(1 << 20) - 1, -(1 << 20), 12345], [-7, 99999, -654321]] {
            assert_eq!(unpack_vector(&pack_vector(v)), v);
        }
    }

    #[test]
    fn dk1_clock_wraps_without_a_jump() {
        let mut decoder = RiftDecoder::new();
        let mut out = Vec::new();
        let mut report = RiftReport {
            model: RiftModel::Dk1,
            sample_count: 1,
            running_sample_count: None,
            timestamp: 65535,
            temperature: 2500,
            samples: [RawSample::default(); 3],
            carried: 1,
            mag: [0; 3],
        };
        decoder.decode(&report, &mut out);
        let t0 = out[0].t_s;
        report.timestamp = 0;
        assert_eq!(decoder.decode(&report, &mut out), 0);
        assert!((out[0].t_s - t0 - 1e-3).abs() < 1e-9);
    }
}
