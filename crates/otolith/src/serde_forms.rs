//! How parameters are written when (de)serialised with `serde`: one form for every
//! consumer (the Python binding's dicts, the C ABI's JSON, calibration files).
//!
//! * Structs: their field names (snake case, units in the names: `time_constant_s` in s,
//!   `rate_rad_s` in rad/s, `…_ut` in µT); unknown fields are an error; missing fields take
//!   their `Default` values, so a partial object sets only what it names.
//! * Named enums (methods): the enum's `name()` string, e.g. `"adaptive"`, `"coning"`.
//! * A vector: 3 numbers `[x, y, z]`; a 3×3 matrix: 3 rows of 3 numbers.
//! * `Option`: `null` (Python `None`) for `None`.
//!
//! Deserialising does not validate: call the parameters' `validate()` afterwards.

use core::fmt;
use core::marker::PhantomData;
use nalgebra::{Matrix3, Vector3};
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::ser::{SerializeSeq, SerializeTuple, Serializer};
use serde::{Deserialize, Serialize};

/// An enum written by name: its variants are [`Named::ALL`], each with a distinct
/// [`Named::name`]. [`named_serde!`] derives `Serialize`/`Deserialize` from the two, so the
/// name table is written once, in `name()`.
pub trait Named: Copy + 'static {
    /// What the enum names, for messages: `"prediction method"`.
    const WHAT: &'static str;
    /// Every variant.
    const ALL: &'static [Self];
    /// The variant's name.
    fn name(self) -> &'static str;
    /// Another accepted name of a variant (kept for compatibility), if any.
    fn alias(_name: &str) -> Option<Self> {
        None
    }
    /// The variant named `name` (or its alias).
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == name).or_else(|| Self::alias(name))
    }
}

/// What a named enum expects, for error messages: `one of "a", "b", "c"`.
pub struct OneOf<T>(pub PhantomData<T>);

impl<T: Named> fmt::Display for OneOf<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        de::Expected::fmt(self, f)
    }
}

impl<T: Named> de::Expected for OneOf<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("one of ")?;
        for (k, v) in T::ALL.iter().enumerate() {
            if k > 0 {
                f.write_str(", ")?;
            }
            write!(f, "\"{}\"", v.name())?;
        }
        Ok(())
    }
}

/// `serialize` of a [`Named`] enum: its name.
pub fn serialize_named<T: Named, S: Serializer>(value: &T, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.serialize_str(value.name())
}

/// `deserialize` of a [`Named`] enum from its name.
pub fn deserialize_named<'de, T: Named, D: Deserializer<'de>>(deserializer: D) -> Result<T, D::Error> {
    struct NameVisitor<T>(PhantomData<T>);
    impl<T: Named> Visitor<'_> for NameVisitor<T> {
        type Value = T;
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            de::Expected::fmt(&OneOf::<T>(PhantomData), f)
        }
        fn visit_str<E: de::Error>(self, name: &str) -> Result<T, E> {
            T::from_name(name).ok_or_else(|| {
                E::custom(format_args!("unknown {} `{}`: use {}", T::WHAT, name, OneOf::<T>(PhantomData)))
            })
        }
    }
    deserializer.deserialize_str(NameVisitor(PhantomData))
}

/// Implements `Serialize` and `Deserialize` of a [`Named`] enum by its names.
macro_rules! named_serde {
    ($ty:ty) => {
        impl serde::Serialize for $ty {
            fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                $crate::serde_forms::serialize_named(self, serializer)
            }
        }
        impl<'de> serde::Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                $crate::serde_forms::deserialize_named(deserializer)
            }
        }
    };
}
pub(crate) use named_serde;

/// Three values written as a sequence (a list, not a tuple, in Python), read from a
/// sequence of exactly three.
#[derive(Clone, Copy, Default)]
struct Seq3<T>([T; 3]);

impl<T: Serialize> Serialize for Seq3<T> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut seq = serializer.serialize_seq(Some(3))?;
        for x in &self.0 {
            seq.serialize_element(x)?;
        }
        seq.end()
    }
}

impl<'de, T: Deserialize<'de> + Copy + Default> Deserialize<'de> for Seq3<T> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Seq3Visitor<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de> + Copy + Default> Visitor<'de> for Seq3Visitor<T> {
            type Value = Seq3<T>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a sequence of 3")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Seq3<T>, A::Error> {
                let mut out = [T::default(); 3];
                for (k, slot) in out.iter_mut().enumerate() {
                    *slot = seq.next_element()?.ok_or_else(|| de::Error::invalid_length(k, &self))?;
                }
                if seq.next_element::<de::IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(4, &self));
                }
                Ok(Seq3(out))
            }
        }
        deserializer.deserialize_seq(Seq3Visitor(PhantomData))
    }
}

type Rows = Seq3<Seq3<f64>>;

/// The rows of a 3×3 matrix.
fn rows(m: &Matrix3<f64>) -> Rows {
    Seq3([0, 1, 2].map(|i| Seq3([m[(i, 0)], m[(i, 1)], m[(i, 2)]])))
}

fn from_rows(rows: Rows) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| rows.0[i].0[j])
}

/// A `Vector3<f64>` as `[x, y, z]` (`#[serde(with = "serde_forms::vector3")]`).
pub mod vector3 {
    use super::*;

    /// Writes `[x, y, z]`.
    pub fn serialize<S: Serializer>(v: &Vector3<f64>, serializer: S) -> Result<S::Ok, S::Error> {
        Seq3([v.x, v.y, v.z]).serialize(serializer)
    }

    /// Reads `[x, y, z]`.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vector3<f64>, D::Error> {
        Seq3::<f64>::deserialize(deserializer).map(|v| Vector3::from(v.0))
    }
}

/// An `Option<Matrix3<f64>>` as 3 rows of 3 numbers, or `null`.
pub mod option_matrix3 {
    use super::*;

    /// Writes the rows, or `null`.
    pub fn serialize<S: Serializer>(m: &Option<Matrix3<f64>>, serializer: S) -> Result<S::Ok, S::Error> {
        m.as_ref().map(rows).serialize(serializer)
    }

    /// Reads the rows, or `null`.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<Matrix3<f64>>, D::Error> {
        Ok(Option::<Rows>::deserialize(deserializer)?.map(from_rows))
    }
}

/// An `Option<MagCalibration>` as the pair `(offset [3] µT, soft_iron 3 rows)`, or `null`.
pub mod option_mag_calibration {
    use super::*;
    use crate::mag_calibration::MagCalibration;

    /// Writes `(offset, soft_iron rows)`, or `null`.
    pub fn serialize<S: Serializer>(c: &Option<MagCalibration>, serializer: S) -> Result<S::Ok, S::Error> {
        match c {
            None => serializer.serialize_none(),
            Some(c) => {
                let mut pair = serializer.serialize_tuple(2)?;
                pair.serialize_element(&Seq3::<f64>(c.offset.into()))?;
                pair.serialize_element(&rows(&c.soft_iron))?;
                pair.end()
            }
        }
    }

    /// Reads `(offset, soft_iron rows)`, or `null`.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<MagCalibration>, D::Error> {
        let pair = Option::<(Seq3<f64>, Rows)>::deserialize(deserializer)?;
        Ok(pair.map(|(offset, soft_iron)| MagCalibration { offset: offset.0.into(), soft_iron: from_rows(soft_iron) }))
    }
}
