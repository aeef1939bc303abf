//! Presets played as animations: a smooth blend from the current control points to the
//! preset's ([`PresetPlayer`]).

use bevy::prelude::*;
use bevy_ffd::prelude::*;

use super::history::set_positions;
use super::presets::Preset;
use super::{DemoLattice, layers};

/// A preset being animated from the current shape.
#[derive(Resource, Default)]
pub struct PresetPlayer {
    active: Option<(Preset, Vec<Vec3>, Vec<Vec3>, f32)>,
    pending: Option<Preset>,
    /// Seconds an animation takes.
    pub duration: f32,
}

impl PresetPlayer {
    /// Starts animating `preset` (after changing divisions if it needs particular ones).
    pub fn play(&mut self, preset: Preset) {
        self.pending = Some(preset);
        self.active = None;
    }

    /// A player whose animations take `duration` seconds.
    pub fn with_duration(duration: f32) -> Self {
        Self {
            duration,
            ..default()
        }
    }

    /// Stops the animation (and a preset waiting for its lattice) where it is.
    pub fn stop(&mut self) {
        self.active = None;
        self.pending = None;
    }

    /// True while a preset is animating or waiting for its lattice.
    pub fn is_playing(&self) -> bool {
        self.active.is_some() || self.pending.is_some()
    }
}

/// Animates presets: a smooth blend from the current positions to the preset's.
pub(super) fn play_presets(
    time: Res<Time>,
    mut player: ResMut<PresetPlayer>,
    mut layers: MessageWriter<layers::AddTopLayer>,
    mut lattices: Query<(&mut FfdLattice, &FfdLatticeState, &Children), With<DemoLattice>>,
    mut points: Query<(&FfdControlPoint, &mut Transform)>,
) {
    let Ok((mut settings, state, cps)) = lattices.single_mut() else {
        return;
    };
    let Some(lattice) = state.control_lattice() else {
        return;
    };
    if let Some(preset) = player.pending {
        if let Some(d) = preset.divisions()
            && (settings.divisions != d || lattice.divisions() != d)
        {
            // Wait for the lattice (and its control-point entities) to be rebuilt.
            if settings.divisions != d {
                settings.divisions = d;
                settings.bases = [FfdBasis::Bernstein; 3];
            }
            return;
        }
        if cps.iter().filter(|e| points.contains(*e)).count() != lattice.point_count() {
            return;
        }
        if preset == Preset::Layers {
            layers.write(layers::AddTopLayer);
        }
        let from = lattice.points().to_vec();
        let to = preset.targets(lattice);
        player.active = Some((preset, from, to, 0.0));
        player.pending = None;
    }
    let duration = player.duration.max(1e-3);
    let Some((_, from, to, t)) = player.active.as_mut() else {
        return;
    };
    *t = (*t + time.delta_secs() / duration).min(1.0);
    let k = *t * *t * (3.0 - 2.0 * *t); // smoothstep
    let blend: Vec<Vec3> = from
        .iter()
        .zip(to.iter())
        .map(|(a, b)| a.lerp(*b, k))
        .collect();
    let done = *t >= 1.0;
    set_positions(state, &mut points, cps, &blend);
    if done {
        player.active = None;
    }
}
