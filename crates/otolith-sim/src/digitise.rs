//! Analogue-to-digital conversion of a reading: quantisation, then saturation.
//!
//! Model: `y = clamp(round(x / q) · q, −r, r)` per axis, with quantisation step `q`
//! (LSB, same unit as `x`; `q = 0` disables quantisation) and full scale `r`.

use nalgebra::Vector3;

/// One axis: `x` rounded to a multiple of `lsb` (when `lsb > 0`), then clamped to `±range`.
pub fn digitise(x: f64, lsb: f64, range: f64) -> f64 {
    let quantised = if lsb > 0.0 { (x / lsb).round() * lsb } else { x };
    quantised.clamp(-range, range)
}

/// [`digitise`] applied to each axis.
pub fn digitise3(v: &Vector3<f64>, lsb: f64, range: f64) -> Vector3<f64> {
    v.map(|x| digitise(x, lsb, range))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantises_and_saturates() {
        assert_eq!(digitise(0.26, 0.1, 1.0), 0.30000000000000004);
        assert_eq!(digitise(0.26, 0.0, 1.0), 0.26);
        assert_eq!(digitise(7.0, 0.1, 1.0), 1.0);
        assert_eq!(digitise(-7.0, 0.0, 1.0), -1.0);
    }
}
