//! Streams the simulator's `fast` preset (seed 1, 1 kHz, magnetometer at 220 Hz) through
//! `Tracker::update` with the default parameters, for an instruction-count profile
//! (docs/speed.md): `valgrind --tool=callgrind target/release/examples/update_profile [seconds]`,
//! then `callgrind_annotate --inclusive=yes`. The simulation runs before the first update,
//! so it can be told apart in the profile; prints the number of updates. With a second
//! argument FILE it also predicts 20, 50 and 100 ms ahead after every update and writes
//! the predictions there (n × 3 × 4 f64, w first), for a bitwise comparison of the
//! predictor before and after a change (not for profiles: the predictions are then counted).

use otolith::{Params, Tracker};
use otolith_sim::{simulate, SimConfig};
use std::hint::black_box;

fn main() {
    let seconds = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let samples = simulate(&SimConfig::fast().with_duration_s(seconds)).samples;
    let mut tracker = Tracker::new(Params::default()).expect("default parameters are valid");
    let Some(path) = std::env::args().nth(2) else {
        for sample in &samples {
            black_box(tracker.update(black_box(sample)));
        }
        println!("{} updates", samples.len());
        return;
    };
    let mut bytes = Vec::with_capacity(samples.len() * 3 * 4 * 8);
    for sample in &samples {
        tracker.update(sample);
        for horizon_s in [0.02, 0.05, 0.1] {
            let q = tracker.predict(horizon_s).expect("a valid horizon").world_from_sensor;
            bytes.extend([q.w, q.i, q.j, q.k].iter().flat_map(|v| v.to_le_bytes()));
        }
    }
    std::fs::write(&path, bytes).expect("the output file");
    println!("{} updates", samples.len());
}
