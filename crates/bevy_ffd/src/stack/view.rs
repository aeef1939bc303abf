//! What a stacked mesh shows of one of its layers, for a step that solves on that layer's
//! lattice alone (volume keeping): read from the `StackState`, written nowhere.

use bevy::prelude::*;

use super::{StackState, weights_of};
use crate::FfdCompose;
use crate::mask::MaskState;
use crate::space::Placement;

/// How a stacked mesh shows one of its layers (mesh space): vertex v at c_v + w_v·F(y_v)
/// with y the points the layer deforms, w = strength·mask its share, and c = (1 − w)·y +
/// `others` (what the other layers add). For a step that solves on that layer's lattice
/// alone: volume keeping.
pub(crate) struct LayerView<'a> {
    pub(crate) placement: &'a Placement,
    pub(crate) points: &'a [Vec3],
    pub(crate) weights: Option<Vec<f32>>,
    pub(crate) others: Option<Vec<Vec3>>,
}

impl StackState {
    /// How the mesh (rest points `rest`, its own mask `own`) shows the layer of
    /// `lattice`; `None` when that is not one of its layers or the layers were not
    /// evaluated yet; `Some(Err(()))` for a sequential layer with layers after it, which
    /// bend its output (what the mesh shows is then not affine in that lattice's points).
    pub(crate) fn view_of<'a>(
        &'a self,
        lattice: Entity,
        rest: &'a [Vec3],
        own: Option<&'a MaskState>,
    ) -> Option<Result<LayerView<'a>, ()>> {
        let n = rest.len();
        let k = self.slots.iter().position(|s| s.lattice == lattice)?;
        let slot = &self.slots[k];
        let placement = slot.placement.as_ref()?;
        let (masked, _) = weights_of(&slot.mask, slot.layer.is_none().then_some(own).flatten());
        let weights = match masked {
            Some(m) => Some(m.iter().map(|m| slot.strength * m).collect()),
            None => (slot.strength != 1.0).then(|| vec![slot.strength; n]),
        };
        let evaluated = |s: &super::Slot| s.positions.len() == n;
        match self.compose {
            FfdCompose::Sequential if k + 1 != self.slots.len() => Some(Err(())),
            FfdCompose::Sequential => {
                let points = match k.checked_sub(1) {
                    Some(before) => &self.slots[before].positions[..],
                    None => rest,
                };
                (points.len() == n).then_some(Ok(LayerView {
                    placement,
                    points,
                    weights,
                    others: None,
                }))
            }
            FfdCompose::Additive => {
                if !self.slots.iter().all(evaluated) {
                    return None;
                }
                let mut others = vec![Vec3::ZERO; n];
                for s in self
                    .slots
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != k)
                    .map(|(_, s)| s)
                {
                    others
                        .iter_mut()
                        .zip(&s.positions)
                        .for_each(|(o, d)| *o += *d);
                }
                Some(Ok(LayerView {
                    placement,
                    points: rest,
                    weights,
                    others: Some(others),
                }))
            }
        }
    }
}
