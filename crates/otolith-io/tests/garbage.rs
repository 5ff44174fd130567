//! Random bytes into every parser: counted or skipped, never a panic. Deterministic
//! (a fixed seed); the long version of this is fuzzing.

use otolith_io::rift::{parse_report, DumpSplitter, RiftDecoder};
use otolith_io::text_line::{LineReader, Units};
use otolith_sim::rng::Rng;

/// `n` bytes drawn from `alphabet` with the workspace's one generator (the simulator's).
fn random_bytes(rng: &mut Rng, n: usize, alphabet: &[u8]) -> Vec<u8> {
    (0..n).map(|_| alphabet[(rng.next_u64() % alphabet.len() as u64) as usize]).collect()
}

const ROUNDS: usize = 2000;

#[test]
fn random_bytes_never_panic_any_parser() {
    let mut rng = Rng::new(1);
    let all: Vec<u8> = (0..=255).collect();
    // Text close to the format makes the line parser go deep.
    let texty = b"0123456789.,-e+nan\n\r# t_sgyro_xaccel_ymag_z";
    let mut reader = LineReader::new(None, Units::default());
    let mut splitter = DumpSplitter::new();
    let mut decoder = RiftDecoder::new();
    let mut out = Vec::new();
    let mut samples = 0;
    for round in 0..ROUNDS {
        let n = (rng.next_u64() % 200) as usize;
        let alphabet: &[u8] = if round % 2 == 0 { &all } else { texty };
        let bytes = random_bytes(&mut rng, n, alphabet);
        reader.push_bytes(&bytes, |s| {
            assert!(s.gyro.iter().chain(s.accel.iter()).all(|v| v.is_finite()));
            samples += 1;
        });
        let _ = otolith_io::freepie::parse_datagram(&bytes);
        // Reports with a valid id and random contents, and random bytes between them.
        let mut report = random_bytes(&mut rng, 64, &all);
        report[0] = if round % 3 == 0 { 0x01 } else { 0x0B };
        splitter.push(&bytes);
        splitter.push(&report);
        while let Some(r) = splitter.next_report() {
            if let Ok(report) = parse_report(r) {
                decoder.decode(&report, &mut out);
                assert!(out.iter().all(|s| s.t_s.is_finite()));
            }
        }
    }
    assert!(reader.malformed > 0 && decoder.counts.reports > 0);
}
