//! Typed errors of otolith.
//!
//! Only construction, validation and fitting return errors. The per-sample update never
//! fails: a bad sample is skipped and counted in the diagnostics instead.

use core::fmt;

/// What went wrong when building an estimator or fitting a calibration.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is out of its valid range; `field` is its path, e.g. `tilt.time_constant_s`.
    InvalidParameter {
        /// Dotted path of the offending field.
        field: &'static str,
        /// What the field must satisfy.
        reason: &'static str,
    },
    /// A fit was given fewer points than it needs.
    TooFewPoints {
        /// Points the fit needs at least.
        needed: usize,
        /// Points it was given.
        got: usize,
    },
    /// The points do not determine the model (coplanar, collinear, repeated, non-finite).
    Degenerate {
        /// Why the problem is degenerate.
        reason: &'static str,
    },
    /// A fit succeeded numerically but is judged too poor to use.
    PoorFit {
        /// Which criterion failed.
        reason: &'static str,
        /// The measured value of that criterion.
        value: f64,
        /// The limit it exceeded.
        limit: f64,
    },
    /// Serialised data (e.g. a saved calibration) could not be read.
    Parse {
        /// What is wrong with the data.
        reason: &'static str,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter { field, reason } => {
                write!(f, "invalid parameter `{field}`: {reason}")
            }
            Error::TooFewPoints { needed, got } => {
                write!(f, "too few points for the fit: needs {needed}, got {got}")
            }
            Error::Degenerate { reason } => write!(f, "degenerate input: {reason}"),
            Error::PoorFit { reason, value, limit } => {
                write!(f, "fit rejected: {reason} is {value:.4}, limit {limit:.4}")
            }
            Error::Parse { reason } => write!(f, "cannot read serialised data: {reason}"),
        }
    }
}

impl core::error::Error for Error {}

/// Checks that `value` is finite and strictly positive, naming `field` otherwise.
pub(crate) fn require_positive(field: &'static str, value: f64) -> Result<(), Error> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter { field, reason: "must be finite and > 0" })
    }
}

/// Checks that `value` is finite and not negative, naming `field` otherwise.
pub(crate) fn require_non_negative(field: &'static str, value: f64) -> Result<(), Error> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter { field, reason: "must be finite and >= 0" })
    }
}
