//! The integrated state of MODEL.md §1 (every node all the time, plus the
//! body's spin) and its second derivatives.

use crate::math::{Real, Vec3};
use crate::model::Model;

/// The integrated state: every node all the time (MODEL.md §1), plus the body's
/// spin when there is a spacecraft. Positions and velocities are stored
/// component by component, the layout the right-hand side streams.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Node positions [m] in the bobbin (body) frame, node 1 (the tip) first.
    pub pos: Components,
    /// Node velocities [m/s] relative to that frame.
    pub vel: Components,
    /// Body spin angle `ψ` [rad] (0 without a spacecraft).
    pub spin_angle: Real,
    /// Body spin rate `Ω` [rad/s] (0 without a spacecraft).
    pub spin_rate: Real,
}

impl State {
    /// The initial conditions (17): every node on the bobbin per (2) at `t = 0`,
    /// node 1 at `Q` with velocity `(r·φ̇(0), 0, 0)`; `Ω(0) = Ω0`, `ψ(0) = 0`.
    pub fn initial(model: &Model) -> State {
        let n = model.nodes();
        let mut state = State {
            pos: Components::zeros(n),
            vel: Components::zeros(n),
            spin_angle: 0.0,
            spin_rate: model.spacecraft.as_ref().map_or(0.0, |s| s.spin_rate),
        };
        for i in 0..n {
            let (p, v) = model.on_bobbin(i, 0.0);
            state.pos.set(i, p);
            state.vel.set(i, v);
        }
        state
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.pos.len()
    }

    /// The first node (0-based) whose position or velocity is not finite, or
    /// the body; `None` when all is finite. A sum answers the common case:
    /// any NaN or infinity in it makes it non-finite (as does an overflow,
    /// which is divergence anyway). It is summed in independent lanes, so
    /// that it is not a chain of dependent additions.
    pub fn first_non_finite(&self) -> Option<NonFinite> {
        let total =
            lane_sum(self.pos.all()) + lane_sum(self.vel.all()) + self.spin_angle + self.spin_rate;
        if total.is_finite() {
            return None;
        }
        let bad = |v: Vec3| !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite());
        (0..self.nodes())
            .find(|&i| bad(self.pos.get(i)) || bad(self.vel.get(i)))
            .map(NonFinite::Node)
            .or_else(|| {
                (!(self.spin_angle.is_finite() && self.spin_rate.is_finite()))
                    .then_some(NonFinite::Body)
            })
    }
}

/// The sum of `values` in eight independent lanes (in no particular order:
/// only whether it is finite is used).
fn lane_sum(values: &[Real]) -> Real {
    const LANES: usize = 8;
    let mut lanes = [0.0; LANES];
    let chunks = values.chunks_exact(LANES);
    let rest: Real = chunks.remainder().iter().sum();
    for chunk in chunks {
        for (lane, x) in lanes.iter_mut().zip(chunk) {
            *lane += x;
        }
    }
    lanes.iter().sum::<Real>() + rest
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

/// A per-node vector quantity stored component by component: every node's
/// x, then every node's y, then every node's z, in one buffer — the layout
/// the right-hand side streams, and one in which a whole-vector operation
/// (a Runge–Kutta stage) is a single loop. Each component is padded with
/// zeros to a multiple of [`Components::LANES`] and one more lane, so that a
/// loop over the nodes (or over node pairs) runs in whole vectors.
#[derive(Debug, Clone, PartialEq)]
pub struct Components {
    nodes: usize,
    stride: usize,
    data: Vec<Real>,
}

impl Components {
    /// The padding's unit: a multiple of every vector width the loops are
    /// compiled for (2 and 4 `f64`), and of their unrolling.
    pub const LANES: usize = 8;

    /// `nodes` zero vectors.
    pub fn zeros(nodes: usize) -> Components {
        let stride = nodes.div_ceil(Self::LANES) * Self::LANES + Self::LANES;
        Components {
            nodes,
            stride,
            data: vec![0.0; 3 * stride],
        }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes
    }

    /// Whether there are no nodes.
    pub fn is_empty(&self) -> bool {
        self.nodes == 0
    }

    /// Every node's x.
    #[inline(always)]
    pub fn x(&self) -> &[Real] {
        &self.data[..self.nodes]
    }

    /// Every node's y.
    #[inline(always)]
    pub fn y(&self) -> &[Real] {
        &self.data[self.stride..self.stride + self.nodes]
    }

    /// Every node's z.
    #[inline(always)]
    pub fn z(&self) -> &[Real] {
        &self.data[2 * self.stride..2 * self.stride + self.nodes]
    }

    /// The x, y and z of every node, to write.
    #[inline(always)]
    pub fn xyz_mut(&mut self) -> (&mut [Real], &mut [Real], &mut [Real]) {
        let nodes = self.nodes;
        let (x, y, z) = self.padded_mut();
        (&mut x[..nodes], &mut y[..nodes], &mut z[..nodes])
    }

    /// The components with their padding: each `len()` rounded up to whole
    /// vectors plus one lane; the padding holds what a loop wrote there.
    #[inline(always)]
    pub fn padded(&self) -> (&[Real], &[Real], &[Real]) {
        let (x, rest) = self.data.split_at(self.stride);
        let (y, z) = rest.split_at(self.stride);
        (x, y, z)
    }

    /// [`padded`](Self::padded), to write.
    #[inline(always)]
    pub fn padded_mut(&mut self) -> (&mut [Real], &mut [Real], &mut [Real]) {
        let (x, rest) = self.data.split_at_mut(self.stride);
        let (y, z) = rest.split_at_mut(self.stride);
        (x, y, z)
    }

    /// All the components, with their padding.
    #[inline(always)]
    pub fn all(&self) -> &[Real] {
        &self.data
    }

    /// All the components, with their padding, to write.
    #[inline(always)]
    pub fn all_mut(&mut self) -> &mut [Real] {
        &mut self.data
    }

    /// Node `i`'s vector.
    #[inline(always)]
    pub fn get(&self, i: usize) -> Vec3 {
        Vec3::new(
            self.data[i],
            self.data[self.stride + i],
            self.data[2 * self.stride + i],
        )
    }

    /// Sets node `i`'s vector.
    #[inline(always)]
    pub fn set(&mut self, i: usize, v: Vec3) {
        let s = self.stride;
        (self.data[i], self.data[s + i], self.data[2 * s + i]) = (v.x, v.y, v.z);
    }

    /// Adds `v` to node `i`'s vector.
    #[inline(always)]
    pub fn add(&mut self, i: usize, v: Vec3) {
        let s = self.stride;
        self.data[i] += v.x;
        self.data[s + i] += v.y;
        self.data[2 * s + i] += v.z;
    }

    /// Every node's vector, in order.
    pub fn iter(&self) -> impl Iterator<Item = Vec3> + '_ {
        (0..self.nodes).map(|i| self.get(i))
    }

    /// Copies `vectors` (one per node) in.
    pub fn load(&mut self, vectors: &[Vec3]) {
        for (i, v) in vectors.iter().enumerate() {
            self.set(i, *v);
        }
    }

    /// Copies the vectors out into `vectors` (one per node).
    pub fn store(&self, vectors: &mut [Vec3]) {
        for (i, v) in vectors.iter_mut().enumerate() {
            *v = self.get(i);
        }
    }
}
