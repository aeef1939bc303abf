//! What a soft lattice is told ([`SoftSettings`], [`Plasticity`]) and what it refuses
//! ([`SoftError`]), with the one check of the settings.

use glam::UVec3;

/// How a soft lattice behaves. Every value must be finite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftSettings {
    /// k in (0, 1]: the fraction of the way to its goal a point's velocity takes it per
    /// step (1: rigid within one step; small: jelly).
    pub stiffness: f32,
    /// d ≥ 0, per second: how fast motion other than the body's rigid motion dies out.
    pub damping: f32,
    /// Half-width of a region in index steps (≥ 1): larger regions are stiffer to bending
    /// and cost more (a region holds up to (2w + 1)³ points).
    pub region: u32,
    /// Dents that stay; `None`: perfectly elastic.
    pub plasticity: Option<Plasticity>,
}

impl Default for SoftSettings {
    fn default() -> Self {
        Self {
            stiffness: 0.5,
            damping: 2.0,
            region: 1,
            plasticity: None,
        }
    }
}

/// Plasticity, in units of the lattice's rest spacing s (the mean distance between
/// neighbouring rest points): a point pushed more than `yield_strain`·s from where its
/// regions hold it moves its own rest place toward where it is, at rate `creep`, by at
/// most `max`·s in all.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plasticity {
    /// ≥ 0: the elastic displacement, in spacings, beyond which the rest shape gives.
    pub yield_strain: f32,
    /// ≥ 0, per second: the fraction of the excess taken per second (∞-like values take
    /// it all in one step; the step takes at most all of it).
    pub creep: f32,
    /// ≥ 0: the largest distance, in spacings, a rest point moves from where it started.
    pub max: f32,
}

/// What a soft lattice refuses.
#[derive(Clone, Debug, PartialEq)]
pub enum SoftError {
    /// A setting out of its range (named, with its value).
    BadSetting {
        /// The setting.
        what: &'static str,
        /// Its value.
        value: f32,
    },
    /// A mass that is not finite and positive.
    BadMass {
        /// The point.
        index: usize,
        /// Its mass.
        value: f32,
    },
    /// A rest point that is not finite, or rest points all in one place.
    BadRest {
        /// The point (the first where all coincide).
        index: usize,
    },
    /// The numbers of rest points, masses and `dims.x·dims.y·dims.z` differ, or a
    /// dimension is 0.
    Counts {
        /// Points per axis.
        dims: UVec3,
        /// Rest points given.
        points: usize,
        /// Masses given.
        masses: usize,
    },
    /// A time step that is not finite and positive.
    BadStep(f32),
}

impl std::fmt::Display for SoftError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BadSetting { what, value } => {
                write!(f, "soft lattice: {what} = {value} is out of range")
            }
            Self::BadMass { index, value } => {
                write!(
                    f,
                    "soft lattice: point {index} has mass {value} (must be finite and > 0)"
                )
            }
            Self::BadRest { index } => write!(f, "soft lattice: rest point {index} is not usable"),
            Self::Counts {
                dims,
                points,
                masses,
            } => write!(
                f,
                "soft lattice: {dims} points per axis, {points} rest points and {masses} masses"
            ),
            Self::BadStep(h) => write!(f, "soft lattice: time step {h} (must be finite and > 0)"),
        }
    }
}

impl std::error::Error for SoftError {}

/// Refuses settings out of their ranges (the first found, named).
pub(super) fn check(s: &SoftSettings) -> Result<(), SoftError> {
    let bad = |what, value| Err(SoftError::BadSetting { what, value });
    if !(s.stiffness > 0.0 && s.stiffness <= 1.0) {
        return bad("stiffness", s.stiffness);
    }
    if !(s.damping >= 0.0 && s.damping.is_finite()) {
        return bad("damping", s.damping);
    }
    if s.region == 0 {
        return bad("region", 0.0);
    }
    if let Some(p) = &s.plasticity {
        for (what, value) in [
            ("plasticity.yield_strain", p.yield_strain),
            ("plasticity.creep", p.creep),
            ("plasticity.max", p.max),
        ] {
            if !(value >= 0.0 && value.is_finite()) {
                return bad(what, value);
            }
        }
    }
    Ok(())
}
