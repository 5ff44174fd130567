//! The batch path: `Tracker::advance` (no per-sample `Output`) leaves the tracker exactly as
//! `Tracker::update` does, and `orientation` / `angular_velocity_world` read afterwards are
//! the `Output`'s fields, also in a recentred output frame.

use otolith::{Params, Tracker};
use otolith_sim::{simulate, SimConfig};

#[test]
fn advance_is_update_without_the_output() {
    let recording = simulate(&SimConfig::default().with_duration_s(20.0));
    let mut updated = Tracker::new(Params::default()).unwrap();
    let mut advanced = Tracker::new(Params::default()).unwrap();
    let recentre_at = recording.samples.len() / 2;
    for (i, sample) in recording.samples.iter().enumerate() {
        if i == recentre_at {
            // From here on the output frame is not the tracker's world frame.
            updated.recenter();
            advanced.recenter();
        }
        let output = updated.update(sample);
        advanced.advance(sample);
        assert_eq!(advanced.orientation(), Some(output.world_from_sensor), "sample {i}");
        assert_eq!(advanced.angular_velocity_world(), output.angular_velocity_world(), "sample {i}");
    }
    assert_ne!(updated.state().output_from_world, otolith::UnitQuaternion::identity());
    assert_eq!(advanced.state(), updated.state());
}
