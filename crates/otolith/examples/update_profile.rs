//! Streams the simulator's `fast` preset (seed 1, 1 kHz, magnetometer at 220 Hz) through
//! `Tracker::update` with the default parameters, for an instruction-count profile
//! (docs/speed.md): `valgrind --tool=callgrind target/release/examples/update_profile [seconds]`,
//! then `callgrind_annotate --inclusive=yes`. The simulation runs before the first update,
//! so it can be told apart in the profile; prints the number of updates.

use otolith::{Params, Tracker};
use otolith_sim::{simulate, SimConfig};
use std::hint::black_box;

fn main() {
    let seconds = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let samples = simulate(&SimConfig::fast().with_duration_s(seconds)).samples;
    let mut tracker = Tracker::new(Params::default()).expect("default parameters are valid");
    for sample in &samples {
        black_box(tracker.update(black_box(sample)));
    }
    println!("{} updates", samples.len());
}
