//! Soft lattices: a lattice's control points as the particles of a soft body, pulled back
//! toward their rest shape by **lattice shape matching** (M. Müller, B. Heidelberger,
//! M. Teschner, M. Gross, *Meshless Deformations Based on Shape Matching*, SIGGRAPH 2005;
//! A. Rivers, D. James, *FastLSM*, SIGGRAPH 2007), with plasticity (dents that stay).
//!
//! Why shape matching and not springs or XPBD constraints: every step moves each point
//! toward a goal that is a rigid copy of the rest shape, so a step is unconditionally
//! stable at any time step and stiffness (nothing to tune against `dt`), a squashed or
//! even inverted lattice recovers (the goal is always a rotation of the rest shape, never
//! a reflection), and plasticity is one more rule: move the rest shape itself.
//!
//! The model. Particle i (a control point) has a mass mᵢ, a position xᵢ, a velocity vᵢ
//! and a rest position x̄ᵢ (all in whatever frame the caller steps in: a body's own frame,
//! or the world). Region r is the cube of points within `region` index steps of point r;
//! particle i lies in Nᵢ regions and lends each the share m̃ᵢ = mᵢ / Nᵢ of its mass, which
//! is what makes the goals conserve linear and angular momentum exactly (below). A step
//! of length h ([`SoftLattice::step`]):
//!
//! 1. centres c_r = Σᵢ∈r m̃ᵢ xᵢ / M_r and c̄_r = Σᵢ∈r m̃ᵢ x̄ᵢ / M_r, with M_r = Σᵢ∈r m̃ᵢ;
//! 2. A_r = Σᵢ∈r m̃ᵢ (xᵢ − c_r)(x̄ᵢ − c̄_r)ᵀ and R_r its rotation (`rotation.rs`);
//! 3. goals gᵢ = (1/Nᵢ) Σ_r∋i [R_r (x̄ᵢ − c̄_r) + c_r];
//! 4. vᵢ += k (gᵢ − xᵢ) / h + a h (k: stiffness, a: an acceleration such as gravity; the
//!    first term has no net momentum, below, and what f32 rounding and a rotation search
//!    not yet converged leave of one is taken out);
//! 5. damping of what is not rigid motion: vᵢ −= min(1, d h) (vᵢ − V − ω × (xᵢ − C)), with C,
//!    V the centre of mass and its velocity and ω = I⁻¹L the body's angular velocity;
//! 6. xᵢ += vᵢ h, then the caller's contacts move xᵢ and vᵢ (out of a floor, say);
//! 7. plasticity: dᵢ = (1/Nᵢ) Σ_r∋i [R_rᵀ (xᵢ − c_r) + c̄_r] − x̄ᵢ is where the regions see
//!    particle i in the rest frame, less its rest place: its elastic displacement (taken
//!    before step 6). Where |dᵢ| > yield·s (s: the rest spacing of the lattice), x̄ᵢ moves
//!    by min(1, creep·h)·(1 − yield·s/|dᵢ|)·dᵢ, and never more than max·s from where it
//!    started.
//!
//! Every sum over a region, and every sum over the regions that hold a particle, is a box
//! sum (FastLSM's separable sums: three one-axis window sums; `boxsum.rs`), so a step
//! costs O(points) whatever the region size; `literal.rs` does steps 1–3 region by region,
//! as written here, and the tests compare the two.
//!
//! Momentum, step 4: Σᵢ mᵢ (gᵢ − xᵢ) = Σ_r Σᵢ∈r m̃ᵢ (R_r(x̄ᵢ − c̄_r) + c_r − xᵢ) = 0, each
//! region's goals having its own centre; and Σᵢ mᵢ xᵢ × (gᵢ − xᵢ) = 0, since for the
//! rotation of A_r = R_r S_r (S_r symmetric) Σᵢ∈r m̃ᵢ (xᵢ − c_r) × R_r(x̄ᵢ − c̄_r) is the axial
//! vector of R_r A_rᵀ − A_r R_rᵀ = R_r S_r R_rᵀ − R_r S_r R_rᵀ = 0. Step 5 takes away
//! Σ m (v − V − ω×r) = 0 and Σ m r × (v − V − ω×r) = L − Iω = 0; step 6 keeps L
//! (Σ m v × v = 0). So with no acceleration and no contact, linear and angular momentum
//! are conserved up to rounding (`tests/soft.rs` checks it).
//!
//! ```
//! use ffd_core::soft::{SoftLattice, SoftSettings};
//! use glam::{UVec3, Vec3};
//!
//! // A 3×3×3 unit cube of points, one of them pulled out and let go.
//! let dims = UVec3::splat(3);
//! let rest: Vec<Vec3> = (0..27)
//!     .map(|i| Vec3::new((i % 3) as f32, (i / 3 % 3) as f32, (i / 9) as f32) * 0.5)
//!     .collect();
//! let mut body = SoftLattice::new(dims, rest.clone(), vec![1.0; 27], SoftSettings::default())?;
//! body.positions_mut()[26] += Vec3::splat(0.2);
//! for _ in 0..600 {
//!     body.step(1.0 / 60.0, Vec3::ZERO, |_, _, _| {})?;
//! }
//! // Back in its rest shape (moved and turned as a whole, by what the pull gave it).
//! let spread = |p: &[Vec3]| p[26].distance(p[0]);
//! assert!((spread(body.positions()) - spread(&rest)).abs() < 1e-3);
//! # Ok::<(), ffd_core::soft::SoftError>(())
//! ```

mod boxsum;
#[cfg(test)]
mod literal;
mod rotation;
mod settings;
mod step;

use settings::check;
pub use settings::{Plasticity, SoftError, SoftSettings};

use glam::{Quat, UVec3, Vec3};

/// A lattice's control points as a soft body (see the module docs for the model).
#[derive(Clone, Debug)]
pub struct SoftLattice {
    settings: SoftSettings,
    dims: UVec3,
    masses: Vec<f32>,
    positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
    /// x̄: the rest shape now (moved by plasticity).
    rest: Vec<Vec3>,
    /// The rest shape it was made with.
    original: Vec<Vec3>,
    spacing: f32,
    /// m̃ᵢ = mᵢ / Nᵢ and Nᵢ (region r is the box around point r: one region per point).
    shares: Vec<f32>,
    counts: Vec<u32>,
    /// M_r = Σᵢ∈r m̃ᵢ.
    region_masses: Vec<f32>,
    /// Each region's last rotation (where its next search starts).
    rotations: Vec<Quat>,
    /// Per-step results (goals, unrotated places) and the box sums' working memory,
    /// kept to reuse their memory.
    goals: Vec<Vec3>,
    unrotated: Vec<Vec3>,
    point_sums: Vec<f32>,
    region_sums: Vec<f32>,
    scratch: Vec<f32>,
}

impl SoftLattice {
    /// A soft body of `dims` points per axis (flat index (i·dims.y + j)·dims.z + k, the
    /// order of [`crate::Lattice::points`]) at rest at `rest`, with `masses`, at rest (zero
    /// velocity).
    ///
    /// # Errors
    /// [`SoftError`] for counts that disagree, a bad mass, rest point or setting.
    pub fn new(
        dims: UVec3,
        rest: Vec<Vec3>,
        masses: Vec<f32>,
        settings: SoftSettings,
    ) -> Result<Self, SoftError> {
        let n = (dims.x as usize) * (dims.y as usize) * (dims.z as usize);
        if n == 0 || rest.len() != n || masses.len() != n {
            return Err(SoftError::Counts {
                dims,
                points: rest.len(),
                masses: masses.len(),
            });
        }
        check(&settings)?;
        if let Some((index, value)) = masses
            .iter()
            .enumerate()
            .find(|(_, m)| !(m.is_finite() && **m > 0.0))
        {
            return Err(SoftError::BadMass {
                index,
                value: *value,
            });
        }
        if let Some(index) = rest.iter().position(|p| !p.is_finite()) {
            return Err(SoftError::BadRest { index });
        }
        let spacing = mean_spacing(dims, &rest);
        if !(spacing > 0.0 && spacing.is_finite()) {
            return Err(SoftError::BadRest { index: 0 });
        }
        let (counts, shares, region_masses) = mass_shares(dims, settings.region, &masses);
        Ok(Self {
            settings,
            dims,
            masses,
            positions: rest.clone(),
            velocities: vec![Vec3::ZERO; n],
            original: rest.clone(),
            rest,
            spacing,
            rotations: vec![Quat::IDENTITY; n],
            shares,
            counts,
            region_masses,
            goals: vec![Vec3::ZERO; n],
            unrotated: vec![Vec3::ZERO; n],
            point_sums: Vec::new(),
            region_sums: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// Changes the settings (the regions are made again when `region` changes).
    ///
    /// # Errors
    /// [`SoftError::BadSetting`]; the old settings are kept.
    pub fn set_settings(&mut self, settings: SoftSettings) -> Result<(), SoftError> {
        check(&settings)?;
        if settings.region != self.settings.region {
            (self.counts, self.shares, self.region_masses) =
                mass_shares(self.dims, settings.region, &self.masses);
            self.rotations.fill(Quat::IDENTITY);
        }
        self.settings = settings;
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &SoftSettings {
        &self.settings
    }

    /// Points per axis.
    pub fn dims(&self) -> UVec3 {
        self.dims
    }

    /// The particles' positions xᵢ.
    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }

    /// The positions, to move (a grab, a teleport).
    pub fn positions_mut(&mut self) -> &mut [Vec3] {
        &mut self.positions
    }

    /// The velocities vᵢ.
    pub fn velocities(&self) -> &[Vec3] {
        &self.velocities
    }

    /// The velocities, to set.
    pub fn velocities_mut(&mut self) -> &mut [Vec3] {
        &mut self.velocities
    }

    /// The rest shape x̄ now (plasticity moves it).
    pub fn rest(&self) -> &[Vec3] {
        &self.rest
    }

    /// The rest shape it was made with.
    pub fn original_rest(&self) -> &[Vec3] {
        &self.original
    }

    /// The masses mᵢ.
    pub fn masses(&self) -> &[f32] {
        &self.masses
    }

    /// The rest spacing s (plasticity's unit of length).
    pub fn spacing(&self) -> f32 {
        self.spacing
    }

    /// Puts every point back at its original rest place, still; the dents go.
    pub fn reset(&mut self) {
        self.rest.copy_from_slice(&self.original);
        self.positions.copy_from_slice(&self.original);
        self.velocities.fill(Vec3::ZERO);
        self.rotations.fill(Quat::IDENTITY);
    }

    /// An impulse J (momentum) at a point of the body, shared among the particles by
    /// `weights` (index, wᵢ; the lattice's basis weights at that point, which sum to 1):
    /// particle i gains momentum wᵢJ, so the body gains J in all, and the side that is
    /// hit gives most.
    pub fn apply_impulse(&mut self, weights: &[(usize, f32)], impulse: Vec3) {
        for (i, w) in weights {
            if let (Some(v), Some(m)) = (self.velocities.get_mut(*i), self.masses.get(*i)) {
                *v += impulse * (*w / *m);
            }
        }
    }

    /// Σ mᵢ (in f64 sums, for checks).
    pub fn mass(&self) -> f32 {
        self.masses.iter().map(|m| f64::from(*m)).sum::<f64>() as f32
    }

    /// The centre of mass C = Σ mᵢ xᵢ / Σ mᵢ.
    pub fn centre_of_mass(&self) -> Vec3 {
        centre_of(&self.positions, &self.masses)
    }

    /// Linear momentum Σ mᵢ vᵢ.
    pub fn linear_momentum(&self) -> Vec3 {
        self.velocities
            .iter()
            .zip(&self.masses)
            .fold(glam::DVec3::ZERO, |s, (v, m)| {
                s + v.as_dvec3() * f64::from(*m)
            })
            .as_vec3()
    }

    /// Angular momentum about the origin, Σ mᵢ xᵢ × vᵢ.
    pub fn angular_momentum(&self) -> Vec3 {
        self.positions
            .iter()
            .zip(&self.velocities)
            .zip(&self.masses)
            .fold(glam::DVec3::ZERO, |s, ((x, v), m)| {
                s + x.as_dvec3().cross(v.as_dvec3()) * f64::from(*m)
            })
            .as_vec3()
    }

    /// Kinetic energy Σ ½ mᵢ |vᵢ|².
    pub fn kinetic_energy(&self) -> f32 {
        self.velocities
            .iter()
            .zip(&self.masses)
            .map(|(v, m)| 0.5 * f64::from(*m) * f64::from(v.length_squared()))
            .sum::<f64>() as f32
    }
}

/// The mean distance between rest points that are neighbours along an axis.
fn mean_spacing(dims: UVec3, rest: &[Vec3]) -> f32 {
    let index = |i: u32, j: u32, k: u32| ((i * dims.y + j) * dims.z + k) as usize;
    let (mut sum, mut count) = (0.0f64, 0u32);
    for i in 0..dims.x {
        for j in 0..dims.y {
            for k in 0..dims.z {
                let p = rest[index(i, j, k)];
                for (next, ok) in [
                    ((i + 1, j, k), i + 1 < dims.x),
                    ((i, j + 1, k), j + 1 < dims.y),
                    ((i, j, k + 1), k + 1 < dims.z),
                ] {
                    if ok {
                        sum += f64::from(p.distance(rest[index(next.0, next.1, next.2)]));
                        count += 1;
                    }
                }
            }
        }
    }
    if count == 0 {
        1.0
    } else {
        (sum / f64::from(count)) as f32
    }
}

/// Nᵢ (how many regions of half-width `w` hold particle i), the shares m̃ᵢ = mᵢ/Nᵢ and
/// the regions' masses M_r = Σᵢ∈r m̃ᵢ.
fn mass_shares(dims: UVec3, w: u32, masses: &[f32]) -> (Vec<u32>, Vec<f32>, Vec<f32>) {
    let counts = boxsum::box_counts(dims, w);
    let shares: Vec<f32> = masses
        .iter()
        .zip(&counts)
        .map(|(m, c)| m / *c as f32)
        .collect();
    let mut region_masses = shares.clone();
    boxsum::box_sums(dims, w, 1, &mut region_masses, &mut Vec::new());
    (counts, shares, region_masses)
}

/// Σ mᵢ pᵢ / Σ mᵢ, summed in f64.
fn centre_of(points: &[Vec3], masses: &[f32]) -> Vec3 {
    let (sum, mass) = points
        .iter()
        .zip(masses)
        .fold((glam::DVec3::ZERO, 0.0f64), |(s, total), (x, m)| {
            (s + x.as_dvec3() * f64::from(*m), total + f64::from(*m))
        });
    (sum / mass).as_vec3()
}
