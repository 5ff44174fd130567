//! Presets: the same seed is the same simulated device in every preset, and the `spin`
//! calibration routine shows the magnetometer the field from every side.

use nalgebra::Vector3;
use otolith::mag_calibration::{direction_coverage, fit_ellipsoid, MagCalibration};
use otolith_sim::{simulate, SimConfig, PRESET_NAMES};

/// Seeds checked for the same-device property.
const SEEDS: [u64; 3] = [1, 2, 7];
/// Smallest direction coverage of the spin routine's readings under the true calibration.
const SPIN_MIN_COVERAGE: f64 = 0.7;
/// Largest error of the hard iron fitted from a spin routine, µT (noise 0.3 µT per reading).
const SPIN_MAX_HARD_IRON_ERROR_UT: f64 = 0.1;

fn short(name: &str, seed: u64) -> SimConfig {
    SimConfig::preset(name).unwrap().reseeded(seed).with_duration_s(1.0)
}

#[test]
fn every_preset_has_a_name_and_is_valid() {
    for name in PRESET_NAMES {
        let config = SimConfig::preset(name).unwrap();
        assert_eq!(config.validate(), Ok(()), "{name}");
    }
    assert!(SimConfig::preset("nope").is_none());
    let spin = SimConfig::spin();
    assert!((30.0..=60.0).contains(&spin.duration_s), "spin lasts {} s", spin.duration_s);
}

#[test]
fn same_seed_same_device_in_every_preset() {
    for seed in SEEDS {
        let reference = simulate(&short("default", seed));
        for name in PRESET_NAMES {
            let other = simulate(&short(name, seed));
            assert_eq!(other.gyro_scale, reference.gyro_scale, "{name} seed {seed}");
            assert_eq!(other.gyro_bias_at_reference, reference.gyro_bias_at_reference, "{name}");
            assert_eq!(other.gyro_bias_per_c, reference.gyro_bias_per_c, "{name}");
            assert_eq!(other.accel_offset, reference.accel_offset, "{name}");
            assert_eq!(other.mag_hard_iron, reference.mag_hard_iron, "{name}");
            assert_eq!(other.mag_soft_iron, reference.mag_soft_iron, "{name}");
            // The same room too, unless the preset puts a magnet in it.
            if other.config.magnets.is_empty() {
                assert_eq!(other.magnetic_field_world, reference.magnetic_field_world, "{name}");
            }
        }
        // A different seed is a different device.
        let different = simulate(&short("default", seed + 100));
        assert_ne!(different.mag_hard_iron, reference.mag_hard_iron);
    }
}

fn mag_readings(recording: &otolith_sim::Recording) -> Vec<Vector3<f64>> {
    recording.samples.iter().filter_map(|s| s.mag).collect()
}

/// The calibration that undoes the simulated `m̃ = S Rᵀ B + h`.
fn true_calibration(recording: &otolith_sim::Recording) -> MagCalibration {
    MagCalibration { offset: recording.mag_hard_iron, soft_iron: recording.mag_soft_iron.try_inverse().unwrap() }
}

#[test]
fn spin_covers_every_direction_and_a_fit_recovers_the_device() {
    for seed in SEEDS {
        let spin = simulate(&SimConfig::spin().reseeded(seed));
        let readings = mag_readings(&spin);
        let truth = true_calibration(&spin);
        let coverage = direction_coverage(&truth, &readings);
        assert!(coverage >= SPIN_MIN_COVERAGE, "seed {seed}: spin coverage {coverage:.3}");
        let fit = fit_ellipsoid(&readings).unwrap();
        let error = (fit.calibration.offset - spin.mag_hard_iron).norm();
        assert!(error <= SPIN_MAX_HARD_IRON_ERROR_UT, "seed {seed}: hard iron off by {error:.3} µT");
        // A seated session does not: that is why the routine exists.
        let seated = simulate(&SimConfig::default().reseeded(seed).with_duration_s(45.0));
        let seated_coverage = direction_coverage(&truth, &mag_readings(&seated));
        assert!(seated_coverage < coverage, "seed {seed}: seated {seated_coverage:.3} vs spin {coverage:.3}");
    }
}
