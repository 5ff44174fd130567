//! Magnetometer calibration in use (paper sec. VI): well-separated raw readings `m̃` (µT)
//! are kept during normal motion and refitted with [`super::fit_ellipsoid`] (or the
//! four-point sphere); a fit of the model `m = S (m̃ − h)` ([`super::model`]) is published
//! only when it passes quality tests and beats the calibration in use.

use super::sphere::fit_four_point_sphere;
use super::ellipsoid::{
    ellipsoid_from_normal_equations, ellipsoid_normal_equations, ellipsoid_rows, Centring, EllipsoidAccumulator, EllipsoidRows,
};
use super::least_squares_sphere::{fit_sphere_centred, sphere_rows, SphereRows};
use super::{at_least, at_most, corrected_rms_residual_ut};
use super::{AutoMagCalibrationParams, EllipsoidFit, MagCalibration};
use crate::error::require_positive;
use crate::Error;
use nalgebra::Vector3;

/// Largest number of points the [`AutoMagCalibrator`] keeps
/// ([`AutoMagCalibrationParams::capacity`] may be smaller).
pub const MAX_CAPACITY: usize = 64;

/// The nearest-point search's block of coordinates (a divisor of [`MAX_CAPACITY`]).
const LANES: usize = 8;

/// Automatic in-use magnetometer calibration (paper sec. VI: "the four points can even be
/// obtained automatically during live use").
///
/// ## Rules
/// * **Collection.** Non-finite readings are ignored and counted. A reading farther than
///   `min_separation_ut` from every kept point is kept; when the set is full it replaces the
///   kept point with the closest neighbour if its own nearest distance is larger (greedy
///   max–min spread). Other readings are dropped. Storage is a fixed array of
///   [`MAX_CAPACITY`] points.
/// * **Fitting.** Every `refit_interval` readings, if the kept set changed since the last
///   attempt and holds at least `min_points`, a fit is attempted (ellipsoid or four-point
///   sphere). It is **accepted** when it is numerically sound, its field strength is within
///   `[min_field_ut, max_field_ut]`, its axis ratio at most `max_axis_ratio`, its relative
///   RMS residual at most `max_rms_residual_fraction`, its coverage at least
///   `min_coverage`, its mean direction length at most `max_mean_direction_length` (the
///   directions not one-sided: a small cap's fit extrapolates, whatever its residual) and
///   its relative offset uncertainty at most
///   `max_offset_uncertainty_fraction`; otherwise it is **rejected** and counted. A
///   rejected ellipsoid (without a sphere that passed) discards every kept point whose
///   corrected magnitude under it is farther from the median corrected magnitude than
///   `3 · max_rms_residual_fraction` of it, whatever test it failed, and when the residual
///   test failed also the kept point with the largest residual (so that outliers, e.g.
///   from a passing magnet or from before one was attached, do not block later fits,
///   whatever number of them the feed caught).
/// * **Publication.** An accepted fit becomes the calibration in use, and
///   [`AutoMagCalibrator::observe`] (or, for an attempt concluded after its reading,
///   [`AutoMagCalibrator::step`] or [`AutoMagCalibrator::finish`]) returns it, when there is
///   none yet; when the current
///   calibration's relative RMS residual on the kept points exceeds the new fit's by more
///   than `min_improvement_fraction` (the data changed, or the old fit extrapolated badly);
///   or when the new fit's offset uncertainty is below `uncertainty_improvement_ratio` times
///   that of the fit in use with a residual on the kept points no worse (more and better
///   spread data). Refits that are merely as good publish nothing, so once calibrated the
///   output is quiet: each publication by the uncertainty rule needs a halving (at the
///   default) of the uncertainty, which the fixed number of kept points bounds.
/// * **Data change.** The running fraction (time constant `mismatch_window_readings`) of
///   readings whose corrected magnitude is off `F` by more than
///   `max_rms_residual_fraction · F` under the calibration in use is kept; when it exceeds
///   one half the kept points are discarded and collection restarts (the calibration in use
///   stays until a better one is published). The test is then disarmed until a calibration
///   is published or set, so that collection can proceed.
/// * **Work ahead.** An attempt's fits depend on the kept points alone. Once the next
///   reading may be an attempt's, [`AutoMagCalibrator::step`] (called between readings)
///   does them one part a call on the kept points as they are (centring and the
///   ellipsoid's normal equations; its solve and quality measures; the sphere fallback);
///   when the attempt comes with the kept points unchanged it only judges and publishes
///   them. Otherwise (the reading was kept, or the steps did not finish) the attempt makes
///   the first missing part at its reading and the steps the others, the last of them
///   concluding it: its publication is then returned by `step`, a few calls after the
///   reading (a reading that comes first finishes the attempt; a caller without steps calls
///   [`AutoMagCalibrator::finish`] after each reading). Either way the same numbers for the
///   same kept points and calibration in use: the attempts' outcomes do not depend on the
///   steps, only when a publication made after its reading comes (a calibration set with
///   [`AutoMagCalibrator::set_current`] in between is the one a pending attempt is judged
///   against).
#[derive(Debug, Clone, PartialEq)]
pub struct AutoMagCalibrator {
    params: AutoMagCalibrationParams,
    points: [Vector3<f64>; MAX_CAPACITY],
    /// Squared distance of each kept point to its nearest other kept point, µT² (∞ when
    /// alone).
    nearest_distance_squared: [f64; MAX_CAPACITY],
    /// Index of that nearest point.
    nearest_index: [usize; MAX_CAPACITY],
    len: usize,
    /// A kept point within the separation of the last dropped reading: the next reading,
    /// close to it, usually is too (tested first, it ends the search).
    hint: usize,
    /// The kept points' coordinates, one array each (x, y, z; infinite past the kept
    /// points): the distances of a reading to all of them are computed two points an
    /// instruction.
    coordinates: [[f64; MAX_CAPACITY]; 3],
    /// The index of the kept point with the smallest nearest distance (the first such), while
    /// the nearest distances are unchanged since it was found.
    crowded: Option<usize>,
    changed_since_attempt: bool,
    readings_since_attempt: usize,
    current: Option<MagCalibration>,
    current_field_strength_ut: f64,
    current_fit: Option<EllipsoidFit>,
    last_fit: Option<EllipsoidFit>,
    last_rejection: Option<Error>,
    mismatch_fraction: f64,
    mismatch_armed: bool,
    fits_attempted: u64,
    rejected_fits: u64,
    calibrations_published: u64,
    ignored_readings: u64,
    data_change_restarts: u64,
    /// Times the kept points were discarded (a data change, or [`AutoMagCalibrator::restart_with`]).
    restarts: u64,
    /// The next attempt's parts done ahead on the kept points as they are.
    work: Work,
    /// Whether [`AutoMagCalibrator::step`] has a part to do.
    due: bool,
    /// A reading was observed since the last step (that update has done its share).
    fed: bool,
    /// An attempt made at a reading whose fits the steps finish (its publication then).
    pending: bool,
}

/// An attempt's fits on one kept set, one part after another (see
/// [`AutoMagCalibrator::step`]), each part's result in place (no copies of the normal
/// equations or the fits between the parts, no rows cleared per fit).
#[derive(Debug, Clone, PartialEq)]
struct Work {
    /// How far the fits have come.
    stage: Stage,
    /// The kept points centred and scaled (from the first part on).
    centred: Centred,
    /// The ellipsoid's normal equations (when `normal` is `Ok`), or why there are none.
    accumulator: EllipsoidAccumulator,
    normal: Result<(), Error>,
    /// The ellipsoid, solved, with its quality measures (from the second part on).
    ellipsoid: Result<EllipsoidFit, Error>,
    /// The sphere fallback when the ellipsoid failed and the sphere passed (the last part).
    sphere: Option<EllipsoidFit>,
    /// Room for the ellipsoid's and the sphere's rows.
    ellipsoid_rows: EllipsoidRows,
    sphere_rows: SphereRows,
}

/// The parts of an attempt's fits done on the kept set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    /// Nothing (or the kept set changed since).
    Nothing,
    /// Centred, and the ellipsoid's normal equations made.
    NormalEquations,
    /// The ellipsoid solved, which fails the quality tests: the sphere fallback is next.
    Ellipsoid,
    /// All fits made: the ellipsoid and, when it failed, the sphere fallback.
    Done,
}

impl Work {
    fn new() -> Self {
        Self {
            stage: Stage::Nothing,
            centred: Centred::empty(),
            accumulator: EllipsoidAccumulator::placeholder(),
            normal: Ok(()),
            ellipsoid: Err(Error::Degenerate { reason: "no fit yet" }),
            sphere: None,
            ellipsoid_rows: ellipsoid_rows(),
            sphere_rows: sphere_rows(),
        }
    }
}

/// Why an attempt's ellipsoid failed, for its sphere fallback.
#[derive(Debug, Clone, PartialEq)]
enum FailedEllipsoid {
    /// No ellipsoid (the error is the attempt's rejection without a sphere).
    Failed(Error),
    /// An ellipsoid that failed the quality tests.
    Rejected { fit: EllipsoidFit, failure: Error },
}

/// An attempt's kept points centred and scaled once for the ellipsoid and its sphere
/// fallback (both centre on the centroid and scale by the RMS distance to it: the same
/// numbers, computed once instead of three times).
#[derive(Debug, Clone, PartialEq)]
struct Centred {
    centring: Centring,
    scaled: [Vector3<f64>; MAX_CAPACITY],
}

impl Centred {
    /// No centring yet.
    fn empty() -> Self {
        Self {
            centring: Centring { finite: false, centroid: Vector3::zeros(), scale: 0.0 },
            scaled: [Vector3::zeros(); MAX_CAPACITY],
        }
    }

    /// Becomes the centring of `points` (at most [`MAX_CAPACITY`]) and the scaled points
    /// (those only when all points are finite).
    fn set(&mut self, points: &[Vector3<f64>]) {
        self.centring = Centring::of(points);
        if self.centring.finite {
            for (scaled, point) in self.scaled.iter_mut().zip(points) {
                *scaled = self.centring.scaled(point);
            }
        }
    }
}

impl AutoMagCalibrator {
    /// A calibrator with no points and no calibration.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] from [`AutoMagCalibrationParams::validate`].
    pub fn new(params: AutoMagCalibrationParams) -> Result<Self, Error> {
        params.validate()?;
        Ok(Self::fresh(params))
    }

    /// The empty state for already validated parameters.
    fn fresh(params: AutoMagCalibrationParams) -> Self {
        Self {
            params,
            points: [Vector3::zeros(); MAX_CAPACITY],
            nearest_distance_squared: [f64::INFINITY; MAX_CAPACITY],
            nearest_index: [0; MAX_CAPACITY],
            len: 0,
            hint: 0,
            coordinates: [[f64::INFINITY; MAX_CAPACITY]; 3],
            crowded: None,
            changed_since_attempt: false,
            readings_since_attempt: 0,
            current: None,
            current_field_strength_ut: 0.0,
            current_fit: None,
            last_fit: None,
            last_rejection: None,
            mismatch_fraction: 0.0,
            mismatch_armed: false,
            fits_attempted: 0,
            rejected_fits: 0,
            calibrations_published: 0,
            ignored_readings: 0,
            data_change_restarts: 0,
            restarts: 0,
            work: Work::new(),
            due: false,
            fed: false,
            pending: false,
        }
    }

    /// The parameters in use.
    pub fn params(&self) -> &AutoMagCalibrationParams {
        &self.params
    }

    /// Forgets everything: kept points, calibration in use, fits and counters.
    pub fn reset(&mut self) {
        *self = Self::fresh(self.params.clone());
    }

    /// Starts from a known calibration (e.g. a saved one) whose corrected field strength is
    /// `field_strength_ut`; later fits must beat it to be published.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when the calibration is not valid or the field strength
    /// is not finite and positive.
    pub fn set_current(
        &mut self,
        calibration: MagCalibration,
        field_strength_ut: f64,
    ) -> Result<(), Error> {
        if !calibration.is_valid() {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.calibration",
                reason: "must be finite with an invertible soft-iron matrix",
            });
        }
        require_positive("mag_calibration.field_strength_ut", field_strength_ut)?;
        self.current = Some(calibration);
        self.current_field_strength_ut = field_strength_ut;
        self.current_fit = None;
        self.mismatch_fraction = 0.0;
        self.mismatch_armed = true;
        Ok(())
    }

    /// As [`AutoMagCalibrator::set_current`], and the kept points are discarded: they were
    /// collected under a hard iron that has gone (a magnet taken off the head), and a fit
    /// of them would publish it again. Collection starts again from the next reading.
    ///
    /// # Errors
    /// As [`AutoMagCalibrator::set_current`].
    pub fn restart_with(
        &mut self,
        calibration: MagCalibration,
        field_strength_ut: f64,
    ) -> Result<(), Error> {
        self.set_current(calibration, field_strength_ut)?;
        self.discard_points();
        Ok(())
    }

    /// Takes one raw reading, µT. Returns `Some` exactly when a new calibration was just
    /// accepted and published (see the rules in the type documentation); an attempt whose
    /// fits were not made ahead publishes later, through [`AutoMagCalibrator::step`] or
    /// [`AutoMagCalibrator::finish`]. Never allocates.
    pub fn observe(&mut self, raw_mag: &Vector3<f64>) -> Option<MagCalibration> {
        if !raw_mag.iter().all(|v| v.is_finite()) {
            self.ignored_readings += 1;
            return None;
        }
        // An attempt still pending (the steps had too few updates) is finished first, on
        // the points it was made at.
        let concluded = if self.pending { self.finish_pending() } else { None };
        self.track_mismatch(raw_mag);
        if self.keep(raw_mag) {
            self.changed_since_attempt = true;
        }
        self.readings_since_attempt += 1;
        let published = if self.readings_since_attempt < self.params.refit_interval
            || !self.changed_since_attempt
            || self.len < self.params.min_points
        {
            None
        } else {
            self.readings_since_attempt = 0;
            self.changed_since_attempt = false;
            self.attempt_fit()
        };
        // The next reading may be an attempt's (unless the kept set stays unchanged): its
        // fits can be made ahead.
        self.fed = true;
        self.due = self.work_due();
        // Both publish only when the pending attempt was concluded at this reading: the
        // later is the one in use.
        published.or(concluded)
    }

    /// Whether the steps have a part to do: an attempt pending, or the next reading may be
    /// an attempt's (unless the kept set stays unchanged) and its fits are not all made.
    fn work_due(&self) -> bool {
        self.pending
            || (self.params.use_ellipsoid
                && self.changed_since_attempt
                && self.len >= self.params.min_points
                && self.readings_since_attempt + 1 >= self.params.refit_interval
                && self.work.stage != Stage::Done)
    }

    /// Finishes the pending attempt's fits and concludes it.
    fn finish_pending(&mut self) -> Option<MagCalibration> {
        while self.work.stage != Stage::Done {
            self.advance_work();
        }
        self.pending = false;
        self.conclude_work()
    }

    /// Concludes an attempt still pending since its reading at once (all its parts now):
    /// for a caller that does not call [`AutoMagCalibrator::step`] between readings. Returns
    /// `Some` exactly when that published a calibration. Nothing pending: `None`.
    pub fn finish(&mut self) -> Option<MagCalibration> {
        if !self.pending {
            return None;
        }
        let published = self.finish_pending();
        self.due = self.work_due();
        published
    }

    /// Does one part of an attempt's fits (see "Work ahead" in the type documentation): to
    /// be called once per update of the caller, after [`AutoMagCalibrator::observe`] if it
    /// had a reading; does nothing in an update that observed one (that update has done
    /// its share) or when nothing is due. Returns `Some` exactly when it concluded an
    /// attempt pending since its reading and published a calibration (as `observe` would
    /// have). Never allocates.
    #[inline]
    pub fn step(&mut self) -> Option<MagCalibration> {
        if !self.due {
            return None;
        }
        if self.fed {
            self.fed = false;
            return None;
        }
        self.advance_work();
        let published = if self.pending && self.work.stage == Stage::Done { self.finish_pending() } else { None };
        self.due = self.work_due();
        published
    }

    /// Number of kept points.
    pub fn point_count(&self) -> usize {
        self.len
    }

    /// The kept points, µT.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points[..self.len]
    }

    /// Fits attempted so far.
    pub fn fits_attempted(&self) -> u64 {
        self.fits_attempted
    }

    /// Fits rejected so far (numerically degenerate or failing a quality test).
    pub fn rejected_fits(&self) -> u64 {
        self.rejected_fits
    }

    /// Calibrations published (returned by [`AutoMagCalibrator::observe`]) so far.
    pub fn calibrations_published(&self) -> u64 {
        self.calibrations_published
    }

    /// Non-finite readings ignored so far.
    pub fn ignored_readings(&self) -> u64 {
        self.ignored_readings
    }

    /// Times the kept points were discarded because readings stopped matching the
    /// calibration in use.
    pub fn data_change_restarts(&self) -> u64 {
        self.data_change_restarts
    }

    /// Times collection started again (a data change, or [`AutoMagCalibrator::restart_with`]):
    /// two publications with the same count are fits of one collection.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// The most recent numerically successful fit, accepted or not (for progress displays).
    pub fn last_fit(&self) -> Option<&EllipsoidFit> {
        self.last_fit.as_ref()
    }

    /// Why the most recent rejected fit was rejected.
    pub fn last_rejection(&self) -> Option<&Error> {
        self.last_rejection.as_ref()
    }

    /// The fit behind the calibration in use (`None` before the first or after
    /// [`AutoMagCalibrator::set_current`]).
    pub fn current_fit(&self) -> Option<&EllipsoidFit> {
        self.current_fit.as_ref()
    }

    /// The calibration in use, if any.
    pub fn current(&self) -> Option<MagCalibration> {
        self.current
    }

    /// Field strength `F` of the calibration in use, µT.
    pub fn current_field_strength_ut(&self) -> Option<f64> {
        self.current.map(|_| self.current_field_strength_ut)
    }

    /// Updates the mismatch fraction and restarts collection when it exceeds one half.
    fn track_mismatch(&mut self, raw_mag: &Vector3<f64>) {
        let Some(calibration) = self.current else {
            return;
        };
        if !self.mismatch_armed {
            return;
        }
        let field = self.current_field_strength_ut;
        let deviation = (calibration.correct(raw_mag).norm() - field) / field;
        let disagrees = !at_most(deviation.abs(), self.params.max_rms_residual_fraction);
        let gain = 1.0 / self.params.mismatch_window_readings as f64;
        let indicator = if disagrees { 1.0 } else { 0.0 };
        self.mismatch_fraction += gain * (indicator - self.mismatch_fraction);
        if self.mismatch_fraction > 0.5 {
            self.discard_points();
            self.mismatch_fraction = 0.0;
            self.mismatch_armed = false;
            self.data_change_restarts += 1;
        }
    }

    /// Discards the kept points (and an attempt at them): collection starts again.
    fn discard_points(&mut self) {
        self.restarts += 1;
        self.len = 0;
        self.coordinates = [[f64::INFINITY; MAX_CAPACITY]; 3];
        self.crowded = None;
        self.work.stage = Stage::Nothing;
        self.changed_since_attempt = false;
    }

    /// Applies the collection rule; true when the kept set changed.
    fn keep(&mut self, reading: &Vector3<f64>) -> bool {
        // Squared distances throughout: no square root per kept point and reading. A reading
        // within the separation of any kept point is dropped, whichever point that is: the
        // hint's tried first.
        let separation_squared = self.params.min_separation_ut * self.params.min_separation_ut;
        if self.hint < self.len && (reading - self.points[self.hint]).norm_squared() <= separation_squared {
            return false;
        }
        // The nearest kept point's squared distance, block by block of `LANES` points without
        // a branch per point (two points an instruction); the first block holding a point
        // within the separation ends the search, that point becoming the hint. The distances
        // are kept only when the reading is.
        let nearest = match self.nearest_squared(reading, separation_squared) {
            Ok(nearest) => nearest,
            Err(within) => {
                self.hint = within;
                return false;
            }
        };
        let index = if self.len < self.params.capacity {
            self.len
        } else {
            let crowded = self.crowded();
            if !(self.nearest_distance_squared[crowded] < nearest) {
                return false;
            }
            crowded
        };
        let mut distances = [0.0; MAX_CAPACITY];
        for (m, distance) in distances[..self.len].iter_mut().enumerate() {
            *distance = self.distance_squared(reading, m);
        }
        self.len = self.len.max(index + 1);
        self.place(index, *reading, &distances);
        true
    }

    /// The squared distance from `reading` to kept point `m`, µT² (`norm_squared`'s order of
    /// operations, so the same value).
    #[inline(always)]
    fn distance_squared(&self, reading: &Vector3<f64>, m: usize) -> f64 {
        let [xs, ys, zs] = &self.coordinates;
        let (dx, dy, dz) = (reading.x - xs[m], reading.y - ys[m], reading.z - zs[m]);
        dx * dx + dy * dy + dz * dz
    }

    /// The squared distance from `reading` to its nearest kept point, µT² (∞ with none), or
    /// the index of a kept point within `separation_squared` of it (the first one of the
    /// first block of [`LANES`] slots that has one): the slots past the kept points are at
    /// infinity.
    fn nearest_squared(&self, reading: &Vector3<f64>, separation_squared: f64) -> Result<f64, usize> {
        let mut nearest = [f64::INFINITY; LANES];
        let [xs, ys, zs] = &self.coordinates;
        for block in 0..self.len.div_ceil(LANES) {
            let range = block * LANES..(block + 1) * LANES;
            let points = xs[range.clone()].iter().zip(&ys[range.clone()]).zip(&zs[range]);
            let mut distances = [0.0; LANES];
            for (distance, ((x, y), z)) in distances.iter_mut().zip(points) {
                let (dx, dy, dz) = (reading.x - x, reading.y - y, reading.z - z);
                *distance = dx * dx + dy * dy + dz * dz;
            }
            let mut within = false;
            for (lane, d) in nearest.iter_mut().zip(&distances) {
                within |= *d <= separation_squared;
                *lane = if *d < *lane { *d } else { *lane };
            }
            if within {
                let lane = distances.iter().position(|d| *d <= separation_squared).unwrap_or(0);
                return Err(block * LANES + lane);
            }
        }
        Ok(nearest.iter().fold(f64::INFINITY, |nearest, d| if *d < nearest { *d } else { nearest }))
    }

    /// The kept point with the smallest nearest distance (the first of equal ones), found
    /// again only after the nearest distances changed.
    fn crowded(&mut self) -> usize {
        if let Some(crowded) = self.crowded {
            return crowded;
        }
        let mut crowded = 0;
        for m in 1..self.len {
            if self.nearest_distance_squared[m] < self.nearest_distance_squared[crowded] {
                crowded = m;
            }
        }
        self.crowded = Some(crowded);
        crowded
    }

    /// Puts `point` at `index` (a new slot or a replacement) and updates nearest distances;
    /// `distances[m]` is the squared distance from `point` to kept point `m` for `m ≠ index`.
    fn place(&mut self, index: usize, point: Vector3<f64>, distances: &[f64; MAX_CAPACITY]) {
        self.crowded = None;
        self.work.stage = Stage::Nothing;
        self.points[index] = point;
        self.set_coordinates(index);
        self.nearest_distance_squared[index] = f64::INFINITY;
        self.nearest_index[index] = index;
        for m in 0..self.len {
            if m == index {
                continue;
            }
            let d = distances[m];
            if d < self.nearest_distance_squared[index] {
                self.nearest_distance_squared[index] = d;
                self.nearest_index[index] = m;
            }
            if self.nearest_index[m] == index {
                self.refresh_nearest(m);
            } else if d < self.nearest_distance_squared[m] {
                self.nearest_distance_squared[m] = d;
                self.nearest_index[m] = index;
            }
        }
    }

    /// Copies kept point `index` into the coordinate arrays.
    fn set_coordinates(&mut self, index: usize) {
        let point = self.points[index];
        for (axis, coordinates) in self.coordinates.iter_mut().enumerate() {
            coordinates[index] = point[axis];
        }
    }

    /// Recomputes the nearest neighbour of kept point `m`.
    fn refresh_nearest(&mut self, m: usize) {
        let mut best = f64::INFINITY;
        let mut best_index = m;
        for k in 0..self.len {
            if k != m {
                let d = (self.points[m] - self.points[k]).norm_squared();
                if d < best {
                    best = d;
                    best_index = k;
                }
            }
        }
        self.nearest_distance_squared[m] = best;
        self.nearest_index[m] = best_index;
    }

    /// Removes kept point `index` (order is not preserved).
    fn remove_point(&mut self, index: usize) {
        if index >= self.len {
            return;
        }
        self.len -= 1;
        self.crowded = None;
        self.work.stage = Stage::Nothing;
        let moved = self.len;
        self.points[index] = self.points[moved];
        self.set_coordinates(index);
        for coordinates in &mut self.coordinates {
            coordinates[moved] = f64::INFINITY;
        }
        self.nearest_distance_squared[index] = self.nearest_distance_squared[moved];
        self.nearest_index[index] = self.nearest_index[moved];
        // Removing a point brings no other point nearer: only the points whose nearest
        // neighbour was the removed one look again (O(n) each, not O(n²) in all); the others
        // keep theirs, renamed when it was the moved point.
        for m in 0..self.len {
            if self.nearest_index[m] == index {
                self.refresh_nearest(m);
            } else if self.nearest_index[m] == moved {
                self.nearest_index[m] = index;
            }
        }
    }

    /// The next part of the ellipsoid attempt's fits on the kept points (nothing when done).
    fn advance_work(&mut self) {
        let Self { params, points, len, work, .. } = self;
        let points = &points[..*len];
        match work.stage {
            Stage::Nothing => {
                work.centred.set(points);
                let Centred { centring, scaled } = &work.centred;
                work.normal = ellipsoid_normal_equations(
                    &mut work.accumulator,
                    &mut work.ellipsoid_rows,
                    points,
                    centring,
                    |i| scaled[i],
                );
                work.stage = Stage::NormalEquations;
            }
            Stage::NormalEquations => {
                work.ellipsoid = match &work.normal {
                    Ok(()) => ellipsoid_from_normal_equations(&work.accumulator, points),
                    Err(error) => Err(error.clone()),
                };
                let passes = work
                    .ellipsoid
                    .as_ref()
                    .is_ok_and(|fit| quality_failure(params, fit, params.min_coverage).is_none());
                work.sphere = None;
                work.stage = if passes { Stage::Done } else { Stage::Ellipsoid };
            }
            Stage::Ellipsoid => {
                // With the ellipsoid configured, the least-squares sphere (hard iron only)
                // when it passes the quality tests with `min_sphere_coverage`.
                if !(params.min_sphere_coverage <= 0.0) {
                    let Centred { centring, scaled } = &work.centred;
                    work.sphere = fit_sphere_centred(points, centring, |i| scaled[i], &mut work.sphere_rows)
                        .ok()
                        .filter(|sphere| quality_failure(params, sphere, params.min_sphere_coverage).is_none());
                }
                work.stage = Stage::Done;
            }
            Stage::Done => {}
        }
    }

    /// Why `fit` fails the quality tests (with coverage limit `min_coverage`), if it does.
    fn quality_failure(&self, fit: &EllipsoidFit, min_coverage: f64) -> Option<Error> {
        quality_failure(&self.params, fit, min_coverage)
    }

    /// One fit attempt with the acceptance and publication rules: the fits made ahead by
    /// [`AutoMagCalibrator::step`] (on these kept points), the missing parts made now.
    fn attempt_fit(&mut self) -> Option<MagCalibration> {
        self.fits_attempted += 1;
        if !self.params.use_ellipsoid {
            return self.conclude(fit_four_point_sphere(self.points()), None);
        }
        if self.work.stage != Stage::Done {
            // Not made ahead (this reading was kept, or the steps had too few updates): the
            // first missing part now, the others by the steps, which conclude the attempt.
            self.advance_work();
            if self.work.stage != Stage::Done {
                self.pending = true;
                return None;
            }
        }
        self.conclude_work()
    }

    /// Concludes an attempt whose fits are all made.
    fn conclude_work(&mut self) -> Option<MagCalibration> {
        // The work belongs to these points: the next ones start afresh.
        self.work.stage = Stage::Nothing;
        let (fit, sphere) = (self.work.ellipsoid.clone(), self.work.sphere);
        self.conclude(fit, sphere)
    }

    /// Judges an attempt's `fit` and, when it fails, its `sphere` fallback (made on the
    /// same points: `None` when there is none or it failed).
    fn conclude(&mut self, fit: Result<EllipsoidFit, Error>, sphere: Option<EllipsoidFit>) -> Option<MagCalibration> {
        let failed = match fit {
            Ok(fit) => {
                self.last_fit = Some(fit);
                match self.quality_failure(&fit, self.params.min_coverage) {
                    None => return self.publish(fit),
                    Some(failure) => FailedEllipsoid::Rejected { fit, failure },
                }
            }
            Err(error) => FailedEllipsoid::Failed(error),
        };
        self.fall_back(failed, sphere)
    }

    /// After a `failed` ellipsoid: a `sphere` that passed (with `min_sphere_coverage`) is
    /// judged for publication; without one the attempt is rejected (and, when the
    /// ellipsoid is valid, the outliers of the median magnitude discarded, and its worst
    /// point when it failed the residual test: [`AutoMagCalibrator::discard_outliers`]).
    fn fall_back(&mut self, failed: FailedEllipsoid, sphere: Option<EllipsoidFit>) -> Option<MagCalibration> {
        match (failed, sphere) {
            (FailedEllipsoid::Failed(_), Some(sphere)) => {
                self.last_fit = Some(sphere);
                // It passed with `min_sphere_coverage`; should it fail `min_coverage`, its
                // fallback is the same sphere (fitted once, not twice).
                self.publish(sphere)
            }
            (FailedEllipsoid::Rejected { .. }, Some(sphere)) => self.publish(sphere),
            (FailedEllipsoid::Failed(error), None) => {
                self.rejected_fits += 1;
                self.last_rejection = Some(error);
                None
            }
            (FailedEllipsoid::Rejected { fit, failure }, None) => {
                if fit.calibration.is_valid() {
                    let residual_failed = !at_most(fit.relative_rms_residual(), self.params.max_rms_residual_fraction);
                    self.discard_outliers(&fit, residual_failed);
                }
                self.rejected_fits += 1;
                self.last_rejection = Some(failure);
                None
            }
        }
    }

    /// Publishes an accepted `fit` when there is no calibration in use or it beats it.
    fn publish(&mut self, fit: EllipsoidFit) -> Option<MagCalibration> {
        if let Some(current) = self.current {
            let field = self.current_field_strength_ut;
            let current_relative =
                corrected_rms_residual_ut(&current, field, self.points()) / field;
            let improvement = current_relative - fit.relative_rms_residual();
            let fits_better = improvement > self.params.min_improvement_fraction;
            let better_determined = self.current_fit.is_some_and(|in_use| {
                fit.offset_uncertainty_ut
                    < self.params.uncertainty_improvement_ratio * in_use.offset_uncertainty_ut
            }) && improvement >= 0.0;
            if !(fits_better || better_determined) {
                return None;
            }
        }
        self.current = Some(fit.calibration);
        self.current_field_strength_ut = fit.field_strength_ut;
        self.current_fit = Some(fit);
        self.mismatch_fraction = 0.0;
        self.mismatch_armed = true;
        self.calibrations_published += 1;
        Some(fit.calibration)
    }

    /// Discards every kept point whose corrected magnitude under the rejected `fit` is
    /// farther from the median corrected magnitude `M` than three times the largest RMS
    /// residual a fit may have (`3 · max_rms_residual_fraction · M`): an outlier no
    /// acceptable fit explains; and, `with_worst` (the fit failed the residual test), the
    /// kept point with the largest residual under `fit`. The median, not the fit's `F`,
    /// because the outliers bend the fit that was rejected. The greedy max–min collection
    /// favours outliers (a passing magnet's readings are far from every other point), so
    /// removing one an attempt would let the time the first fit passes depend on how many of
    /// them the feed happened to catch. Outliers are discarded whatever test the fit failed:
    /// a fit that passed the residual test but not the offset uncertainty's (the readings
    /// from before a magnet was attached, kept among those with it) was otherwise made
    /// again on the same points at every attempt (BROAD 33: a fit of the magnet published
    /// at 58 s, or none until it was off, by the start's timing; docs/method.md).
    fn discard_outliers(&mut self, fit: &EllipsoidFit, with_worst: bool) {
        let mut magnitudes = [0.0; MAX_CAPACITY];
        for (magnitude, p) in magnitudes.iter_mut().zip(self.points()) {
            *magnitude = fit.calibration.correct(p).norm();
        }
        let mut worst = 0;
        let mut worst_residual = -1.0;
        for (m, magnitude) in magnitudes[..self.len].iter().enumerate() {
            let residual = (magnitude - fit.field_strength_ut).abs();
            if residual > worst_residual {
                worst_residual = residual;
                worst = m;
            }
        }
        let mut sorted = magnitudes;
        let sorted = &mut sorted[..self.len];
        sorted.sort_unstable_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let limit = 3.0 * self.params.max_rms_residual_fraction * median;
        // Backwards, so that removal (which moves the last point into the freed slot) moves
        // only points already judged; the worst last, by its index.
        let mut m = self.len;
        while m > 0 {
            m -= 1;
            if !(with_worst && m == worst) && (magnitudes[m] - median).abs() > limit {
                self.remove_point(m);
                self.changed_since_attempt = true;
                if worst == self.len {
                    worst = m;
                }
            }
        }
        if with_worst {
            self.remove_point(worst);
            self.changed_since_attempt = true;
        }
    }
}

/// Why `fit` fails the quality tests of `p` (with coverage limit `min_coverage`), if it does.
fn quality_failure(p: &AutoMagCalibrationParams, fit: &EllipsoidFit, min_coverage: f64) -> Option<Error> {
    let field = fit.field_strength_ut;
    if !fit.calibration.is_valid() || !field.is_finite() {
        return Some(Error::Degenerate { reason: "fit is not finite" });
    }
    if field < p.min_field_ut {
        return Some(Error::PoorFit {
            reason: "field strength below plausible range (µT)",
            value: field,
            limit: p.min_field_ut,
        });
    }
    if field > p.max_field_ut {
        return Some(Error::PoorFit {
            reason: "field strength above plausible range (µT)",
            value: field,
            limit: p.max_field_ut,
        });
    }
    if !at_most(fit.axis_ratio(), p.max_axis_ratio) {
        return Some(Error::PoorFit {
            reason: "ellipsoid axis ratio",
            value: fit.axis_ratio(),
            limit: p.max_axis_ratio,
        });
    }
    if !at_most(fit.relative_rms_residual(), p.max_rms_residual_fraction) {
        return Some(Error::PoorFit {
            reason: "relative RMS residual",
            value: fit.relative_rms_residual(),
            limit: p.max_rms_residual_fraction,
        });
    }
    if !at_least(fit.coverage, min_coverage) {
        return Some(Error::PoorFit {
            reason: "direction coverage",
            value: fit.coverage,
            limit: min_coverage,
        });
    }
    if !at_most(fit.mean_direction_length, p.max_mean_direction_length) {
        return Some(Error::PoorFit {
            reason: "directions one-sided (mean direction length)",
            value: fit.mean_direction_length,
            limit: p.max_mean_direction_length,
        });
    }
    if !at_most(fit.relative_offset_uncertainty(), p.max_offset_uncertainty_fraction) {
        return Some(Error::PoorFit {
            reason: "relative offset uncertainty",
            value: fit.relative_offset_uncertainty(),
            limit: p.max_offset_uncertainty_fraction,
        });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math;

    #[test]
    fn kept_points_stay_separated_and_nearest_distances_consistent() {
        let params =
            AutoMagCalibrationParams { capacity: 16, min_points: 10, ..Default::default() };
        let mut calibrator = AutoMagCalibrator::new(params.clone()).unwrap();
        // A deterministic spiral over a sphere of radius 40, many more readings than room.
        for k in 0..2000 {
            let t = k as f64 * 0.01;
            let z = math::cos(t * 0.37);
            let r = math::sqrt(1.0 - z * z);
            let reading = Vector3::new(r * math::cos(t * 5.0), r * math::sin(t * 5.0), z) * 40.0;
            let _ = calibrator.observe(&reading);
        }
        let n = calibrator.point_count();
        assert_eq!(n, 16);
        for i in 0..n {
            let mut best = f64::INFINITY;
            for j in 0..n {
                if i != j {
                    let d = (calibrator.points[i] - calibrator.points[j]).norm();
                    assert!(d > params.min_separation_ut);
                    best = best.min(d);
                }
            }
            assert!((calibrator.nearest_distance_squared[i] - best * best).abs() < 1e-6);
        }
        calibrator.remove_point(3);
        assert_eq!(calibrator.point_count(), 15);
        calibrator.reset();
        assert_eq!(calibrator.point_count(), 0);
        assert_eq!(calibrator.current(), None);
    }

    /// BROAD trial 33's hard iron at 2 cm (µT) and the field's strength there.
    const MAGNET_UT: Vector3<f64> = Vector3::new(-2.9, -0.3, 27.5);
    const FIELD_UT: f64 = 45.0;
    /// A kept point off the magnet's sphere by more than this (µT) is one from before it.
    const ON_SPHERE_TOLERANCE_UT: f64 = 1.0;

    /// A fit rejected on a test other than the residual's (here its offset uncertainty:
    /// BROAD 33, the readings from before a magnet was attached kept among those with it,
    /// 18 attempts at the same points) still discards the readings no fit of the magnet
    /// explains, and only those.
    #[test]
    fn a_fit_rejected_on_its_uncertainty_discards_the_outliers_of_the_median() {
        let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
        // Before the magnet: the field straight through the sensor's z, 42 µT down, which a
        // 27.5 µT hard iron along z puts 25 µT off the magnet's sphere.
        let before = [Vector3::new(16.0, 0.0, -41.6), Vector3::new(0.0, 16.0, -41.6), Vector3::new(-16.0, 0.0, -41.6)];
        for reading in before {
            let _ = calibrator.observe(&reading);
        }
        // With it: a seated range of directions on the magnet's sphere.
        for k in 0..400 {
            let t = k as f64 * 0.05;
            let (pitch, yaw) = (0.6 * math::sin(0.7 * t), 1.75 * math::sin(0.23 * t));
            let direction = Vector3::new(math::cos(pitch) * math::cos(yaw), math::cos(pitch) * math::sin(yaw), math::sin(pitch));
            let _ = calibrator.observe(&(MAGNET_UT + FIELD_UT * direction));
        }
        let off_sphere = |c: &AutoMagCalibrator| {
            c.points().iter().filter(|p| ((*p - MAGNET_UT).norm() - FIELD_UT).abs() > ON_SPHERE_TOLERANCE_UT).count()
        };
        let (outliers, kept) = (off_sphere(&calibrator), calibrator.point_count());
        assert!(outliers >= 1, "the readings from before the magnet are kept: {outliers}");
        let fit = EllipsoidFit {
            calibration: MagCalibration::from_offset(MAGNET_UT),
            field_strength_ut: FIELD_UT,
            rms_residual_ut: 0.5 * calibrator.params.max_rms_residual_fraction * FIELD_UT,
            coverage: 0.5,
            mean_direction_length: 0.5,
            radii_ut: Vector3::repeat(FIELD_UT),
            offset_uncertainty_ut: 2.0,
            point_count: kept,
        };
        let failure = quality_failure(&calibrator.params, &fit, calibrator.params.min_coverage).expect("rejected");
        assert!(failure.to_string().contains("uncertainty"), "{failure}");
        assert_eq!(calibrator.fall_back(FailedEllipsoid::Rejected { fit, failure }, None), None);
        assert_eq!(off_sphere(&calibrator), 0);
        assert_eq!(calibrator.point_count(), kept - outliers, "only the outliers are discarded");
    }

    /// The attempts' outcomes do not depend on the steps (only when a publication comes:
    /// at the reading, or a few steps later when the attempt's fits were not made ahead);
    /// each step does one part, and no update makes all of an attempt's parts.
    #[test]
    fn steps_make_the_attempts_fits_one_part_an_update() {
        let params = AutoMagCalibrationParams { refit_interval: 20, ..Default::default() };
        let mut reference = AutoMagCalibrator::new(params.clone()).unwrap();
        let mut stepped = AutoMagCalibrator::new(params).unwrap();
        let (mut made_ahead, mut made_after, mut published) = (0, 0, 0);
        for k in 0..12000 {
            // A spiral over an ellipsoid (semi-axes 45, 50, 55 µT) about an offset that moves
            // half-way (the data-change restart), with a magnet's reading now and then (the
            // residual test's discards).
            let offset = if k < 6000 { Vector3::new(12.0, -7.0, 20.0) } else { Vector3::new(-25.0, 14.0, 3.0) };
            let magnet = if k % 97 == 0 { Vector3::new(70.0, -40.0, 0.0) } else { Vector3::zeros() };
            let t = k as f64 * 0.013;
            let z = math::cos(t * 0.31);
            let r = math::sqrt(1.0 - z * z);
            let reading =
                offset + magnet + Vector3::new(45.0 * r * math::cos(t * 4.0), 50.0 * r * math::sin(t * 4.0), 55.0 * z);
            // The reference concludes every attempt at its reading.
            let mut expected = reference.observe(&reading);
            expected = expected.or(reference.finish());
            assert!(!reference.pending);
            // Four updates between readings.
            let attempts = stepped.fits_attempted();
            let prepared = stepped.work.stage == Stage::Done;
            let mut got = stepped.observe(&reading);
            if stepped.fits_attempted() > attempts {
                if stepped.pending {
                    // One part at the reading, the others in the steps.
                    assert_eq!(stepped.work.stage, Stage::NormalEquations, "reading {k}");
                    made_after += 1;
                } else {
                    assert!(prepared, "reading {k}: an attempt not made ahead is pending");
                    made_ahead += 1;
                }
            }
            for _ in 0..4 {
                let (before, pending) = (stepped.work.stage, stepped.pending);
                let concluded = stepped.step();
                got = got.or(concluded);
                let after = stepped.work.stage;
                let one_part = match (before, after) {
                    (Stage::Nothing, Stage::NormalEquations) => true,
                    (Stage::NormalEquations, Stage::Ellipsoid | Stage::Done) => true,
                    (Stage::Ellipsoid, Stage::Done) => true,
                    // Concluded with its last part.
                    (Stage::NormalEquations | Stage::Ellipsoid, Stage::Nothing) => pending && !stepped.pending,
                    (same, again) => same == again,
                };
                assert!(one_part, "reading {k}: {before:?} -> {after:?}");
            }
            assert!(!stepped.pending, "reading {k}: concluded within four updates");
            assert_eq!(expected, got, "reading {k}");
            published += usize::from(got.is_some());
            assert_eq!(reference.points(), stepped.points());
        }
        assert_eq!(reference.fits_attempted(), stepped.fits_attempted());
        assert_eq!(reference.calibrations_published(), stepped.calibrations_published());
        assert_eq!(reference.rejected_fits(), stepped.rejected_fits());
        assert_eq!(reference.last_fit(), stepped.last_fit());
        assert_eq!(reference.current_fit(), stepped.current_fit());
        assert_eq!(reference.last_rejection(), stepped.last_rejection());
        assert_eq!(reference.data_change_restarts(), stepped.data_change_restarts());
        assert!(made_ahead >= 3 && made_after >= 3, "{made_ahead} made ahead, {made_after} after");
        assert!(published >= 2, "{published} published");
        assert!(stepped.rejected_fits() >= 1 && stepped.data_change_restarts() >= 1,
                "{} rejected, {} restarts", stepped.rejected_fits(), stepped.data_change_restarts());
    }

}
