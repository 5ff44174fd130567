//! Temporary diagnostic (issue 8, seed 36): 9D and 6D wander, and the heading the
//! magnetometer's reference asks for, over time.
use otolith::{Params, Tracker, UnitQuaternion};
use otolith_sim::heading_wander::{signed_heading_error, wrap};
use otolith_sim::{simulate, SimConfig};

fn unwrapped(errors: &mut Vec<f64>, e: f64) {
    let v = match errors.last() { Some(l) => l + wrap(e - l), None => e };
    errors.push(v);
}
fn median(ts: &[f64], es: &[f64]) -> f64 {
    let mut w: Vec<f64> = ts.iter().zip(es).filter(|(t, _)| **t >= 5.0 && **t <= 15.0).map(|(_, e)| *e).collect();
    w.sort_by(f64::total_cmp);
    w[w.len() / 2]
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(36);
    let step: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(5.0);
    let mut base = Params::default();
    for a in args.iter().skip(3) { let (k, v) = a.split_once('=').unwrap(); let _ = (k, v); 
        if k == "tau" { base.yaw.time_constant_s = v.parse().unwrap(); } if k == "remake" { base.yaw.remake_reference_on_refit = v == "true"; } }
    let recording = simulate(&SimConfig::default().reseeded(seed).with_duration_s(300.0));
    let params = Params { gyro_scale: Some(recording.gyro_scale), accel_offset_mps2: recording.accel_offset, ..base };
    let ts: Vec<f64> = recording.truth.iter().map(|t| t.t_s).collect();
    // 6D
    let mut tracker = Tracker::new(params.clone()).unwrap();
    let mut e6 = Vec::new();
    for (s, t) in recording.samples_without_mag().iter().zip(&recording.truth) {
        let o = tracker.update(s);
        unwrapped(&mut e6, signed_heading_error(&o.world_from_sensor, &t.world_from_sensor));
    }
    let m6 = median(&ts, &e6);
    // 9D
    let mut tracker = Tracker::new(params.clone()).unwrap();
    let mut e9 = Vec::new();
    let mut target = Vec::new();
    let mut rows = Vec::new();
    for (s, t) in recording.samples.iter().zip(&recording.truth) {
        let o = tracker.update(s);
        unwrapped(&mut e9, signed_heading_error(&o.world_from_sensor, &t.world_from_sensor));
        let st = tracker.state();
        // The heading error the reference asks for: e such that rot(e)·q_true·m_cal has heading θ_r.
        let tgt = match (s.mag, st.yaw.reference) {
            (Some(raw), Some(r)) if st.mag_verified => {
                let f = t.world_from_sensor * st.mag_calibration.correct(&raw);
                Some(wrap(r.heading_rad - f.y.atan2(f.x)))
            }
            _ => None,
        };
        target.push(tgt);
        rows.push((st.counts.mag_calibrations, st.yaw.reference.map(|r| r.heading_rad)));
    }
    let m9 = median(&ts, &e9);
    println!("seed {seed}: t  w9  w6  target9(mean over step)  calibrations  ref heading (deg)");
    let mut next = step;
    let (mut sum, mut n) = (0.0, 0);
    let _ = UnitQuaternion::<f64>::identity();
    for i in 0..ts.len() {
        if let Some(x) = target[i] { sum += wrap(x - e9[i]) + e9[i] - m9; n += 1; }
        if ts[i] >= next {
            println!("{:6.0} {:7.3} {:7.3} {:>8} {} {:?}", ts[i], (e9[i] - m9).to_degrees(), (e6[i] - m6).to_degrees(),
                if n > 0 { format!("{:7.3}", (sum / n as f64).to_degrees()) } else { "-".into() }, rows[i].0,
                rows[i].1.map(|h| h.to_degrees()));
            next += step; sum = 0.0; n = 0;
        }
    }
    let rms = |e: &[f64], m: f64| { let v: Vec<f64> = ts.iter().zip(e).filter(|(t, _)| **t >= 5.0).map(|(_, x)| (x - m).powi(2)).collect(); (v.iter().sum::<f64>() / v.len() as f64).sqrt().to_degrees() };
    println!("rms w9 {:.3} w6 {:.3}", rms(&e9, m9), rms(&e6, m6));
}
