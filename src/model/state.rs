//! The integrated state of MODEL.md §1 (every node all the time, plus the
//! body's spin) and its second derivatives.

use crate::math::{Real, Vec3};
use crate::model::Model;

/// The integrated state: every node all the time (MODEL.md §1), plus the body's
/// spin when there is a spacecraft.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Node positions [m] in the bobbin (body) frame, node 1 (the tip) first.
    pub pos: Vec<Vec3>,
    /// Node velocities [m/s] relative to that frame.
    pub vel: Vec<Vec3>,
    /// Body spin angle `ψ` [rad] (0 without a spacecraft).
    pub spin_angle: Real,
    /// Body spin rate `Ω` [rad/s] (0 without a spacecraft).
    pub spin_rate: Real,
}

impl State {
    /// The initial conditions (17): every node on the bobbin per (2) at `t = 0`,
    /// node 1 at `Q` with velocity `(r·φ̇(0), 0, 0)`; `Ω(0) = Ω0`, `ψ(0) = 0`.
    pub fn initial(model: &Model) -> State {
        let (pos, vel) = (0..model.nodes()).map(|i| model.on_bobbin(i, 0.0)).unzip();
        State {
            pos,
            vel,
            spin_angle: 0.0,
            spin_rate: model.spacecraft.as_ref().map_or(0.0, |s| s.spin_rate),
        }
    }

    /// A zeroed state of the same shape (for workspaces).
    pub fn zeros_like(&self) -> State {
        State {
            pos: vec![Vec3::zeros(); self.pos.len()],
            vel: vec![Vec3::zeros(); self.vel.len()],
            spin_angle: 0.0,
            spin_rate: 0.0,
        }
    }

    /// The first node (0-based) whose position or velocity is not finite, or
    /// the body; `None` when all is finite. A single sum answers the common case: any NaN or infinity in it
    /// makes it non-finite (as does an overflow, which is divergence anyway).
    pub fn first_non_finite(&self) -> Option<NonFinite> {
        let total: Real = self
            .pos
            .iter()
            .zip(&self.vel)
            .map(|(p, v)| p.x + p.y + p.z + v.x + v.y + v.z)
            .sum::<Real>()
            + self.spin_angle
            + self.spin_rate;
        if total.is_finite() {
            return None;
        }
        let bad = |v: &Vec3| !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite());
        (0..self.pos.len())
            .find(|&i| bad(&self.pos[i]) || bad(&self.vel[i]))
            .map(NonFinite::Node)
            .or_else(|| {
                (!(self.spin_angle.is_finite() && self.spin_rate.is_finite()))
                    .then_some(NonFinite::Body)
            })
    }
}

/// Where a state went non-finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NonFinite {
    /// Node, 0-based.
    Node(usize),
    /// The body's spin angle or rate.
    Body,
}

/// Second derivatives of the generalised coordinates.
#[derive(Debug, Clone)]
pub struct Rates {
    /// Node accelerations [m/s²] relative to the bobbin (body) frame.
    pub acc: Vec<Vec3>,
    /// Body angular acceleration `Ω̇` [rad/s²].
    pub spin_accel: Real,
}

impl Rates {
    /// Zeroed rates for `nodes` nodes.
    pub fn new(nodes: usize) -> Rates {
        Rates {
            acc: vec![Vec3::zeros(); nodes],
            spin_accel: 0.0,
        }
    }
}
