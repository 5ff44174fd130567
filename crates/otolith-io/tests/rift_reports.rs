//! Rift DK1 / DK2 reports built from a simulated session with the documented layout decode
//! back to the samples within quantisation; clock wraps, multi-sample reports, missed
//! samples and bad reports are handled.

mod common;

use otolith_io::rift::{parse_report, DumpSplitter, ReportError, RiftDecoder, RiftModel, ACCEL_SCALE_MPS2, GYRO_SCALE_RAD_S, MAG_SCALE_UT};

/// Half a count of each quantity, plus rounding of the float arithmetic.
const GYRO_TOLERANCE: f64 = 0.5 * GYRO_SCALE_RAD_S + 1e-12;
const ACCEL_TOLERANCE: f64 = 0.5 * ACCEL_SCALE_MPS2 + 1e-12;
const MAG_TOLERANCE: f64 = 0.5 * MAG_SCALE_UT + 1e-12;
const TIME_TOLERANCE_S: f64 = 1e-9;

fn decode_all(reports: &[Vec<u8>]) -> (Vec<otolith::Sample>, RiftDecoder) {
    let mut decoder = RiftDecoder::new();
    let (mut all, mut out) = (Vec::new(), Vec::new());
    for bytes in reports {
        decoder.decode(&parse_report(bytes).unwrap(), &mut out);
        all.extend_from_slice(&out);
    }
    (all, decoder)
}

fn check(model: RiftModel, per_report: impl Fn(usize) -> usize, start_ticks: u64, drop: &[usize]) -> u64 {
    let session = common::session(3.0, 7);
    let (reports, kept) = common::reports(model, &session, per_report, start_ticks, drop);
    let (decoded, decoder) = decode_all(&reports);
    assert_eq!(decoded.len(), kept.len());
    let t0 = decoded[0].t_s - kept[0].t_s;
    for (d, k) in decoded.iter().zip(&kept) {
        assert!((d.t_s - t0 - k.t_s).abs() < TIME_TOLERANCE_S, "{model:?}: time {} vs {}", d.t_s - t0, k.t_s);
        assert!((d.gyro - k.gyro).amax() <= GYRO_TOLERANCE, "{model:?}: gyro");
        assert!((d.accel - k.accel).amax() <= ACCEL_TOLERANCE, "{model:?}: accel");
        // One temperature per report (its last sample's): within one 0.01 °C step of each.
        assert!((d.temperature_c.unwrap() - k.temperature_c.unwrap()).abs() <= 0.015 + 1e-9);
    }
    // One mag reading per report, on its last sample: the newest the report carried.
    let with_mag = decoded.iter().filter(|s| s.mag.is_some()).count();
    assert_eq!(with_mag, reports.len());
    let mag_truth: Vec<_> = session.iter().filter_map(|s| s.mag).collect();
    for m in decoded.iter().filter_map(|s| s.mag).filter(|m| m.norm() > 0.0).take(50) {
        assert!(mag_truth.iter().any(|t| (t - m).amax() <= MAG_TOLERANCE), "{model:?}: mag");
    }
    assert_eq!(decoder.counts.samples, kept.len() as u64);
    decoder.counts.missed_samples
}

#[test]
fn dk1_one_to_three_samples_per_report_with_clock_wrap() {
    // Starts 1.5 s before the 16-bit ms clock wraps; a 3 s session crosses it.
    for per in [1, 2, 3] {
        assert_eq!(check(RiftModel::Dk1, |_| per, 65_536 - 1_500, &[]), 0);
    }
    assert_eq!(check(RiftModel::Dk1, |r| 1 + r % 3, 65_000, &[]), 0);
}

#[test]
fn dk2_one_and_two_samples_per_report_with_clock_wrap() {
    // 32-bit µs clock, wrapping 1 s into the session.
    for per in [1, 2] {
        assert_eq!(check(RiftModel::Dk2, |_| per, (1u64 << 32) - 1_000_000, &[]), 0);
    }
}

#[test]
fn missed_reports_are_counted() {
    // Reports 10, 11 and 500 are lost: 3 samples each on the DK1 (by the clock), 2 each on
    // the DK2 (by the running sample count).
    assert_eq!(check(RiftModel::Dk1, |_| 3, 0, &[10, 11, 500]), 9);
    assert_eq!(check(RiftModel::Dk2, |_| 2, 5, &[10, 11, 500]), 6);
}

#[test]
fn a_count_above_what_the_report_carries_is_missed_samples() {
    let session = common::session(0.05, 1);
    let (mut reports, _) = common::reports(RiftModel::Dk1, &session, |_| 3, 0, &[]);
    // Report 1 says 5 samples were taken (it carries 3) and its clock moved 5 ms.
    reports[1][1] = 5;
    let t = u16::from_le_bytes([reports[1][2], reports[1][3]]) + 2;
    reports[1][2..4].copy_from_slice(&t.to_le_bytes());
    let mut decoder = RiftDecoder::new();
    let mut out = Vec::new();
    decoder.decode(&parse_report(&reports[0]).unwrap(), &mut out);
    assert_eq!(decoder.decode(&parse_report(&reports[1]).unwrap(), &mut out), 2);
    assert_eq!(out.len(), 3);
}

#[test]
fn truncated_oversized_and_unknown_reports_are_errors_not_panics() {
    let session = common::session(0.01, 1);
    let (reports, _) = common::reports(RiftModel::Dk2, &session, |_| 2, 0, &[]);
    let good = &reports[0];
    assert!(matches!(parse_report(&good[..40]), Err(ReportError::Truncated { len: 40, needed: 64 })));
    let mut long = good.clone();
    long.extend_from_slice(&[0; 10]);
    assert!(matches!(parse_report(&long), Err(ReportError::Oversized(74))));
    assert!(matches!(parse_report(&[0x42; 64]), Err(ReportError::UnknownReportId(0x42))));
    assert!(matches!(parse_report(&[]), Err(ReportError::Empty)));
    // Every prefix and every single-byte corruption decodes or fails cleanly.
    for n in 0..good.len() {
        let _ = parse_report(&good[..n]);
        for value in [0u8, 0x7F, 0xFF] {
            let mut bad = good.clone();
            bad[n] = value;
            if let Ok(report) = parse_report(&bad) {
                RiftDecoder::new().decode(&report, &mut Vec::new());
            }
        }
    }
}

#[test]
fn dump_splitter_skips_garbage_and_keeps_the_truncated_tail() {
    let session = common::session(0.02, 3);
    let (dk1, _) = common::reports(RiftModel::Dk1, &session, |_| 2, 0, &[]);
    let mut splitter = DumpSplitter::new();
    splitter.push(&[0x00, 0x55, 0xAA]);
    splitter.push(&dk1[0]);
    splitter.push(&dk1[1][..30]);
    assert_eq!(splitter.next_report(), Some(dk1[0].as_slice()));
    assert_eq!(splitter.next_report(), None);
    assert_eq!((splitter.garbage_bytes, splitter.remainder()), (3, 30));
}
