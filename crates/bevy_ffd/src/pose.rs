//! Lattice poses: control-point offsets from rest, as values and as asset files.

pub use crate::problem::PoseError;
use bevy::asset::io::Reader;
use bevy::asset::{AssetLoader, LoadContext};
use bevy::prelude::*;
use ffd_core::Lattice;
use serde::{Deserialize, Serialize};

use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::FfdLatticeState;
use crate::{FfdControlPoint, FfdWeight};

/// [`FfdApplyPose`], and `.pose.ron` files as [`FfdPose`] assets where the app has an
/// `AssetServer`. Needs [`FfdCorePlugin`](crate::FfdCorePlugin).
pub struct FfdPosePlugin;

impl Plugin for FfdPosePlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<FfdPose>().add_observer(apply_pose);
    }

    /// Pose files need the asset server (absent in the most minimal apps). Looked for
    /// here, not in `build`, so that the plugin may come before `DefaultPlugins`.
    fn finish(&self, app: &mut App) {
        if app.world().contains_resource::<AssetServer>()
            && !app.world().contains_resource::<Assets<FfdPose>>()
        {
            app.init_asset::<FfdPose>()
                .init_asset_loader::<FfdPoseLoader>();
        }
    }
}

/// A lattice pose: every control point's offset from its rest position, in the lattice's
/// normalized coordinates (s, t, u): an offset of (0.5, 0, 0) moves a point half the
/// lattice's width along S. A pose therefore survives moving, rotating and rescaling the
/// lattice, and applies to any lattice with the same divisions.
///
/// Capture one with [`FfdPose::capture`], blend two with [`FfdPose::lerp`], put one on a
/// lattice with the [`FfdApplyPose`] event, and save or load it as a `.pose.ron` file
/// ([`FfdPose::to_ron`]; the plugin registers the asset loader).
#[derive(Asset, Reflect, Serialize, Deserialize, Clone, Debug, PartialEq)]
#[reflect(Debug, Clone, PartialEq)]
pub struct FfdPose {
    /// (l, m, n).
    pub divisions: [u32; 3],
    /// Offsets (Δs, Δt, Δu) from rest, by flat index (i, then j, then k fastest).
    pub offsets: Vec<[f32; 3]>,
    /// NURBS weights by flat index, if any differs from 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<Vec<f32>>,
}

impl FfdPose {
    /// The pose of `lattice` (for example [`FfdLatticeState::control_lattice`]).
    pub fn capture(lattice: &Lattice) -> Self {
        let to_stu = lattice.frame().inverse_axes();
        Self {
            divisions: lattice.divisions().to_array(),
            offsets: lattice
                .points()
                .iter()
                .zip(lattice.rest_points())
                .map(|(p, r)| (to_stu * (*p - *r)).to_array())
                .collect(),
            weights: lattice.weights().map(<[f32]>::to_vec),
        }
    }

    /// The rest pose (every offset zero) for `divisions`.
    pub fn rest(divisions: UVec3) -> Self {
        let n = ((divisions.x + 1) * (divisions.y + 1) * (divisions.z + 1)) as usize;
        Self {
            divisions: divisions.to_array(),
            offsets: vec![[0.0; 3]; n],
            weights: None,
        }
    }

    /// Checks the whole pose against a lattice of `divisions`: the counts, then every
    /// offset and weight.
    ///
    /// # Errors
    /// The first [`PoseError`] found.
    pub fn validate(&self, divisions: UVec3) -> Result<(), PoseError> {
        let pose = UVec3::from_array(self.divisions);
        if pose != divisions {
            return Err(PoseError::Divisions {
                pose,
                lattice: divisions,
            });
        }
        let expected = ((divisions + 1).as_u64vec3().element_product()) as usize;
        if self.offsets.len() != expected {
            return Err(PoseError::OffsetCount {
                found: self.offsets.len(),
                expected,
            });
        }
        if let Some(index) = self
            .offsets
            .iter()
            .position(|o| !Vec3::from_array(*o).is_finite())
        {
            return Err(PoseError::NonFiniteOffset { index });
        }
        if let Some(weights) = &self.weights {
            if weights.len() != expected {
                return Err(PoseError::WeightCount {
                    found: weights.len(),
                    expected,
                });
            }
            if let Some(index) = weights.iter().position(|w| !(w.is_finite() && *w > 0.0)) {
                return Err(PoseError::BadWeight {
                    index,
                    weight: weights[index],
                });
            }
        }
        Ok(())
    }

    /// Control-point positions (in the lattice entity's space) that put `lattice` in this
    /// pose, by flat index.
    ///
    /// # Errors
    /// [`PoseError`] when the pose does not fit `lattice` or has bad values
    /// ([`FfdPose::validate`]).
    pub fn positions(&self, lattice: &Lattice) -> Result<Vec<Vec3>, PoseError> {
        self.validate(lattice.divisions())?;
        let axes = lattice.frame().axes();
        Ok(lattice
            .rest_points()
            .iter()
            .zip(&self.offsets)
            .map(|(r, o)| *r + axes * Vec3::from_array(*o))
            .collect())
    }

    /// The pose `t` of the way from `self` to `other` (offsets and weights linearly).
    ///
    /// # Errors
    /// [`PoseError::Divisions`] or [`PoseError::OffsetCount`] when `other` is for other
    /// divisions or has another number of offsets than `self`.
    pub fn lerp(&self, other: &Self, t: f32) -> Result<Self, PoseError> {
        if self.divisions != other.divisions {
            return Err(PoseError::Divisions {
                pose: UVec3::from_array(other.divisions),
                lattice: UVec3::from_array(self.divisions),
            });
        }
        if self.offsets.len() != other.offsets.len() {
            return Err(PoseError::OffsetCount {
                found: other.offsets.len(),
                expected: self.offsets.len(),
            });
        }
        let offsets = self
            .offsets
            .iter()
            .zip(&other.offsets)
            .map(|(a, b)| {
                Vec3::from_array(*a)
                    .lerp(Vec3::from_array(*b), t)
                    .to_array()
            })
            .collect();
        let n = self.offsets.len();
        let weights = match (&self.weights, &other.weights) {
            (None, None) => None,
            (a, b) => {
                let one = vec![1.0; n];
                let (a, b) = (a.as_ref().unwrap_or(&one), b.as_ref().unwrap_or(&one));
                Some(a.iter().zip(b).map(|(a, b)| a + (b - a) * t).collect())
            }
        };
        Ok(Self {
            divisions: self.divisions,
            offsets,
            weights,
        })
    }

    /// The pose as RON text, the format of `.pose.ron` files.
    pub fn to_ron(&self) -> String {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .expect("a pose is plain data")
    }

    /// Reads a pose from RON text (only parsed: [`FfdPose::validate`] checks it).
    ///
    /// # Errors
    /// RON's error when the text is not a pose.
    pub fn from_ron(text: &str) -> Result<Self, ron::error::SpannedError> {
        ron::de::from_str(text)
    }
}

/// Trigger on a lattice entity to put it in `pose` (its control points' `Transform`s and
/// weights are set, so undo, animation and scenes see an ordinary move). A pose for other
/// divisions, or with NaN offsets or weights that are not positive, is refused whole
/// ([`Problem::BadPose`], raised once until a good pose is applied).
#[derive(EntityEvent, Clone, Debug)]
pub struct FfdApplyPose {
    /// The lattice.
    pub entity: Entity,
    /// The pose.
    pub pose: FfdPose,
}

fn apply_pose(
    event: On<FfdApplyPose>,
    lattices: Query<(&FfdLatticeState, Option<&Children>)>,
    mut points: Query<(&FfdControlPoint, &mut Transform, &FfdWeight)>,
    mut problems: ResMut<FfdProblems>,
    mut commands: Commands,
) {
    let Ok((state, children)) = lattices.get(event.entity) else {
        return;
    };
    let Some(control) = state.control_lattice() else {
        warn!(
            "bevy_ffd: {}: FfdApplyPose before the lattice was laid out (its first \
             PostUpdate); pose not applied",
            event.entity
        );
        return;
    };
    // The whole pose is checked before any point moves: a refused pose changes nothing.
    let positions = match event.pose.positions(control) {
        Ok(p) => p,
        Err(e) => {
            problems.raise(event.entity, Problem::BadPose(e));
            return;
        }
    };
    problems.clear(event.entity, ProblemKind::BadPose);
    for &c in children.into_iter().flatten() {
        if let Ok((point, mut t, w)) = points.get_mut(c)
            && let Some(i) = control.index_of(point.index)
        {
            if t.translation != positions[i] {
                t.translation = positions[i];
            }
            let weight = event.pose.weights.as_ref().map_or(1.0, |ws| ws[i]);
            if w.0 != weight {
                // (Immutable: inserted, which `Sync` is told of.)
                commands.entity(c).insert(FfdWeight(weight));
            }
        }
    }
}

/// Loads `.pose.ron` files as [`FfdPose`] assets.
#[derive(Default, TypePath)]
pub struct FfdPoseLoader;

impl AssetLoader for FfdPoseLoader {
    type Asset = FfdPose;
    type Settings = ();
    type Error = std::io::Error;

    async fn load(
        &self,
        reader: &mut dyn Reader,
        _settings: &(),
        _context: &mut LoadContext<'_>,
    ) -> Result<FfdPose, Self::Error> {
        crate::text_asset::load_text(reader, FfdPose::from_ron).await
    }

    fn extensions(&self) -> &[&str] {
        &["pose.ron"]
    }
}
