//! The integrated state of MODEL.md §1 (every node all the time, plus the
//! body's spin) and its second derivatives.

use crate::math::{Real, Vec3};
use crate::model::Model;
use crate::model::dynamics::Accelerations;
use crate::model::energy::Work;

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
    /// A dynamic reel's angle `φ` [rad] (0 under a prescribed law: `φ(t)` is the law's).
    pub reel_angle: Real,
    /// A dynamic reel's rate `φ̇` [rad/s] (0 under a prescribed law).
    pub reel_rate: Real,
    /// The energy account's work since the start [J] (0 when it is off).
    pub work: Work,
    /// The spin control's angular impulse since the start [N·m·s]
    /// (`spacecraft.torque`; 0 without one): booked against `H`.
    pub control_impulse: Real,
    /// The state's estimated global error, where the run carries it
    /// (`run.error_estimate` on an implicit adaptive run).
    pub error: Option<Box<StateError>>,
}

/// A state's global error to first order, the integrated state less the
/// exact solution, as an implicit method carries it beside the run: node by
/// node (the nodes on the bobbin, placed by the law, have none) and of the
/// scalars ([`Scalars`]: the spin rate's; the others are left at 0).
#[derive(Debug, Clone, PartialEq)]
pub struct StateError {
    /// Of each node's position [m].
    pub pos: Vec<Vec3>,
    /// Of each node's velocity [m/s].
    pub vel: Vec<Vec3>,
    /// Of the scalars.
    pub scalars: Scalars,
    /// The local error of the step that ended here (positions [m],
    /// velocities [m/s], scalars), not yet in the error above: the next
    /// step carries it in, and its method damps the stiff part of it that
    /// the estimate of the local error holds at full size.
    pub local: (Vec<Vec3>, Vec<Vec3>, Scalars),
}

impl StateError {
    /// No error, for `nodes` nodes.
    pub fn zero(nodes: usize) -> StateError {
        let zeros = vec![Vec3::zeros(); nodes];
        StateError {
            pos: zeros.clone(),
            vel: zeros.clone(),
            scalars: Scalars::default(),
            local: (zeros.clone(), zeros, Scalars::default()),
        }
    }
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
            reel_angle: 0.0,
            reel_rate: model.bobbin.law.reel().map_or(0.0, |r| r.initial_rate),
            work: Work::default(),
            control_impulse: 0.0,
            error: None,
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

    /// Sets `self` to the Hermite interpolant between `start` and `end`,
    /// `h` [s] apart, at the fraction `s` ∈ [0, 1] of the way: positions
    /// (and the spin and reel angles) from the values, first and second derivatives at
    /// both ends, a quintic (exact for polynomials of degree 5, local error
    /// `O(h⁶)`), or without the start's second derivatives a quartic
    /// (`O(h⁵)`); the velocities (and spin and reel rates) its derivative.
    ///
    /// Only nodes `..nodes` are set (the others, on the bobbin, are the caller's).
    pub fn interpolate(
        &mut self,
        start: Endpoint<'_>,
        end: Endpoint<'_>,
        (h, s): (Real, Real),
        nodes: usize,
    ) {
        let end_acc = end.acc.expect("the end of a step has its accelerations");
        let (x0, v0) = (start.state.pos.all(), start.state.vel.all());
        let (x1, v1, a1) = (end.state.pos.all(), end.state.vel.all(), end_acc.acc.all());
        let hermite = Hermite::at(h, s, start.acc.is_some());
        let stride = self.pos.stride;
        let (pos, vel) = (self.pos.all_mut(), self.vel.all_mut());
        // each component's run of nodes `..nodes`
        for first in [0, stride, 2 * stride] {
            for k in first..first + nodes {
                let a0 = start.acc.map_or(0.0, |a| a.acc.all()[k]);
                (pos[k], vel[k]) = hermite.of([x0[k], v0[k]], a0, [x1[k], v1[k], a1[k]]);
            }
        }
        (self.spin_angle, self.spin_rate) = hermite.of(
            [start.state.spin_angle, start.state.spin_rate],
            start.acc.map_or(0.0, |a| a.spin_accel),
            [
                end.state.spin_angle,
                end.state.spin_rate,
                end_acc.spin_accel,
            ],
        );
        (self.reel_angle, self.reel_rate) = hermite.of(
            [start.state.reel_angle, start.state.reel_rate],
            start.acc.map_or(0.0, |a| a.reel_accel),
            [
                end.state.reel_angle,
                end.state.reel_rate,
                end_acc.reel_accel,
            ],
        );
        // the error carried beside them, linear between the ends
        if let (Some(e0), Some(e1), Some(e)) = (
            start.state.error.as_deref(),
            end.state.error.as_deref(),
            self.error.as_deref_mut(),
        ) {
            let linear = |a: Vec3, b: Vec3| a + (b - a) * s;
            for k in 0..nodes {
                e.pos[k] = linear(e0.pos[k], e1.pos[k]);
                e.vel[k] = linear(e0.vel[k], e1.vel[k]);
            }
            e.scalars = e0.scalars.add(s, &e1.scalars.add(-1.0, &e0.scalars));
        }
    }

    /// The first node (0-based) whose position or velocity is not finite, or
    /// the body; `None` when all is finite. A sum answers the common case:
    /// any NaN or infinity in it makes it non-finite (as does an overflow,
    /// which is divergence anyway). It is summed in independent lanes, so
    /// that it is not a chain of dependent additions.
    pub fn first_non_finite(&self) -> Option<NonFinite> {
        let total = lane_sum(self.pos.all())
            + lane_sum(self.vel.all())
            + self.spin_angle
            + self.spin_rate
            + self.reel_angle
            + self.reel_rate;
        if total.is_finite() {
            return None;
        }
        let bad = |v: Vec3| !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite());
        (0..self.nodes())
            .find(|&i| bad(self.pos.get(i)) || bad(self.vel.get(i)))
            .map(NonFinite::Node)
            .or_else(|| {
                (!(self.spin_angle.is_finite()
                    && self.spin_rate.is_finite()
                    && self.reel_angle.is_finite()
                    && self.reel_rate.is_finite()))
                .then_some(NonFinite::Body)
            })
    }
}

/// How many entries [`Scalars`] has.
pub const SCALARS: usize = 8;

/// How many of a stage's unknowns are scalars beside the nodes'
/// accelerations ([`Scalars::formed`]): `Ω̇` and a dynamic reel's `φ̈`.
pub const SCALAR_UNKNOWNS: usize = 2;

/// The state's degrees of freedom beside the nodes, and the integrals booked
/// beside the motion, as one vector `y` that the methods step whole without
/// naming its entries: `ẏ` is [`Scalars::rates`]. In order: the body's spin
/// angle `ψ` [rad] and rate `Ω` [rad/s], a dynamic reel's angle `φ` [rad]
/// and rate `φ̇` [rad/s] (each 0 where there is none), and the energy
/// account's work [J] ([`Work`]: drive, damping, forces; 0 while it is off),
/// and the spin control's angular impulse [N·m·s] (0 without one).
///
/// A new degree of freedom or integral is one more entry here: in
/// [`State::scalars`] and [`State::set_scalars`], its rate in
/// [`rates`](Self::rates), and, for an implicit method, its part in a stage
/// ([`formed`](Self::formed), [`QUADRATURE`](Self::QUADRATURE)).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Scalars(pub [Real; SCALARS]);

/// How an implicit method adds a quadrature's increment `h·Σ b_j·ẏ_j` to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quadrature {
    /// Summed over the stages, then added (the spin angle).
    Summed,
    /// Added stage by stage (the energy account's work: the order it has
    /// been booked in, so that its outputs stay bitwise those of
    /// `unspool-model-7`).
    StageByStage,
}

impl Scalars {
    const SPIN_RATE: usize = 1;
    const REEL_ANGLE: usize = 2;
    const REEL_RATE: usize = 3;

    /// The entries that enter no right-hand side (`ψ`, the work), and how:
    /// an implicit method integrates them from their rates at its stages
    /// with its weights, and solves the others (`None`) with the stages.
    pub const QUADRATURE: [Option<Quadrature>; SCALARS] = {
        use Quadrature::{StageByStage, Summed};
        [
            Some(Summed),
            None,
            None,
            None,
            Some(StageByStage),
            Some(StageByStage),
            Some(StageByStage),
            Some(Summed),
        ]
    };

    /// The body's spin angle `ψ` [rad] (a stage's: its known part).
    #[inline]
    pub fn spin_angle(&self) -> Real {
        self.0[0]
    }

    /// The body's spin rate `Ω` [rad/s], as the right-hand side reads it.
    #[inline]
    pub fn spin_rate(&self) -> Real {
        self.0[Self::SPIN_RATE]
    }

    /// A dynamic reel's angle and rate `(φ, φ̇)` [rad, rad/s], as the
    /// right-hand side reads them.
    #[inline]
    pub fn reel(&self) -> (Real, Real) {
        (self.0[Self::REEL_ANGLE], self.0[Self::REEL_RATE])
    }

    /// The same scalars with the spin rate `spin_rate` [rad/s].
    #[inline]
    pub fn with_spin_rate(&self, spin_rate: Real) -> Scalars {
        let mut scalars = *self;
        scalars.0[Self::SPIN_RATE] = spin_rate;
        scalars
    }

    /// The same scalars with a dynamic reel's angle and rate `reel`.
    #[inline]
    pub fn with_reel(&self, (angle, rate): (Real, Real)) -> Scalars {
        let mut scalars = *self;
        (scalars.0[Self::REEL_ANGLE], scalars.0[Self::REEL_RATE]) = (angle, rate);
        scalars
    }

    /// `ẏ` at a stage whose scalars are `self`, with the scalar
    /// accelerations `accel` ([`Accelerations::scalar_accelerations`]) and
    /// the energy account's `power` [W] and the spin control's torque
    /// `control` [N·m]: `(Ω, Ω̇, φ̇, φ̈, power, control)`.
    #[inline]
    pub fn rates(&self, accel: [Real; SCALAR_UNKNOWNS], power: &Work, control: Real) -> Scalars {
        let [spin_accel, reel_accel] = accel;
        Scalars([
            self.spin_rate(),
            spin_accel,
            self.0[Self::REEL_RATE],
            reel_accel,
            power.drive,
            power.damping,
            power.forces,
            control,
        ])
    }

    /// Of a rate vector ([`rates`](Self::rates)): the scalar accelerations
    /// it holds, `[Ω̇, φ̈]`.
    #[inline]
    pub fn accelerations(&self) -> [Real; SCALAR_UNKNOWNS] {
        [self.0[Self::SPIN_RATE], self.0[Self::REEL_RATE]]
    }

    /// `self + weight·rate`, entry by entry.
    #[inline]
    pub fn add(&self, weight: Real, rate: &Scalars) -> Scalars {
        Scalars(std::array::from_fn(|k| self.0[k] + weight * rate.0[k]))
    }

    /// A stage's scalars solved with it, from their known part `self`
    /// (`y_n + h·Σ a_ij·ẏ_j`) and the stage's scalar unknowns, the
    /// accelerations `unknowns` ([`SCALAR_UNKNOWNS`]): `Ω = Ω_known + hγ·Ω̇`,
    /// `φ̇ = φ̇_known + hγ·φ̈`, `φ = φ_known + hγ·φ̇_known + (hγ)²·φ̈` (`hg`
    /// = `hγ` [s]). The quadratures keep their known part.
    #[inline]
    pub fn formed(&self, hg: Real, unknowns: [Real; SCALAR_UNKNOWNS]) -> Scalars {
        let [spin_accel, reel_accel] = unknowns;
        let mut stage = *self;
        stage.0[Self::SPIN_RATE] = self.0[Self::SPIN_RATE] + hg * spin_accel;
        stage.0[Self::REEL_RATE] = self.0[Self::REEL_RATE] + hg * reel_accel;
        stage.0[Self::REEL_ANGLE] =
            self.0[Self::REEL_ANGLE] + hg * self.0[Self::REEL_RATE] + hg * hg * reel_accel;
        stage
    }
}

impl State {
    /// The scalars of the state ([`Scalars`]).
    #[inline]
    pub fn scalars(&self) -> Scalars {
        let w = &self.work;
        Scalars([
            self.spin_angle,
            self.spin_rate,
            self.reel_angle,
            self.reel_rate,
            w.drive,
            w.damping,
            w.forces,
            self.control_impulse,
        ])
    }

    /// Sets the state's scalars.
    #[inline]
    pub fn set_scalars(&mut self, scalars: &Scalars) {
        let [
            spin_angle,
            spin_rate,
            reel_angle,
            reel_rate,
            drive,
            damping,
            forces,
            control_impulse,
        ] = scalars.0;
        self.control_impulse = control_impulse;
        (self.spin_angle, self.spin_rate) = (spin_angle, spin_rate);
        (self.reel_angle, self.reel_rate) = (reel_angle, reel_rate);
        self.work = Work {
            drive,
            damping,
            forces,
        };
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
    /// The body's spin angle or rate, or a dynamic reel's.
    Body,
}

/// One end of an interpolated step: the state, and its node accelerations
/// [m/s²], `Ω̇` and a dynamic reel's `φ̈` [rad/s²] where they are known.
#[derive(Debug, Clone, Copy)]
pub struct Endpoint<'a> {
    pub state: &'a State,
    pub acc: Option<&'a Accelerations>,
}

/// The Hermite polynomial through `x0, v0` (and `a0`, when given) at 0 and
/// `x1, v1, a1` at `h` [s], at `s·h`, as weights of those values: its value
/// `Σ w_j·y_j` and derivative `Σ w′_j·y_j` with `y = [x0, v0, a0, x1, v1, a1]`,
/// the same for every component of a step (so that a component costs six
/// products a sum). With the start's accelerations the quintic, exact for
/// degree 5; without, the quartic (exact for degree 4, `a0`'s weights 0).
#[derive(Debug, Clone, Copy)]
struct Hermite {
    value: [Real; 6],
    slope: [Real; 6],
}

impl Hermite {
    /// The weights at the fraction `s` of a step of `h` [s], `quintic` with
    /// the start's accelerations.
    fn at(h: Real, s: Real, quintic: bool) -> Hermite {
        // each of x0, h·v0, h²·a0, x1, h·v1, h²·a1: its polynomial in s,
        // coefficients of s⁰..s⁵
        const QUINTIC: [[Real; 6]; 6] = [
            [1.0, 0.0, 0.0, -10.0, 15.0, -6.0],
            [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
            [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
            [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
            [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
            [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
        ];
        const QUARTIC: [[Real; 6]; 6] = [
            [1.0, 0.0, -6.0, 8.0, -3.0, 0.0],
            [0.0, 1.0, -3.0, 3.0, -1.0, 0.0],
            [0.0; 6],
            [0.0, 0.0, 6.0, -8.0, 3.0, 0.0],
            [0.0, 0.0, -3.0, 5.0, -2.0, 0.0],
            [0.0, 0.0, 0.5, -1.0, 0.5, 0.0],
        ];
        let basis = if quintic { &QUINTIC } else { &QUARTIC };
        let scale = [1.0, h, h * h, 1.0, h, h * h];
        let mut weights = Hermite {
            value: [0.0; 6],
            slope: [0.0; 6],
        };
        for (j, coefficients) in basis.iter().enumerate() {
            let (mut value, mut slope) = (0.0, 0.0);
            for (p, &c) in coefficients.iter().enumerate().rev() {
                value = value * s + c;
                if p > 0 {
                    slope = slope * s + p as Real * c;
                }
            }
            weights.value[j] = value * scale[j];
            weights.slope[j] = slope * scale[j] / h;
        }
        weights
    }

    /// The value and derivative through `[x0, v0]`, `a0` (0 without) and `[x1, v1, a1]`.
    #[inline(always)]
    fn of(&self, [x0, v0]: [Real; 2], a0: Real, [x1, v1, a1]: [Real; 3]) -> (Real, Real) {
        let y = [x0, v0, a0, x1, v1, a1];
        let (w, u) = (&self.value, &self.slope);
        let mut value = 0.0;
        let mut slope = 0.0;
        for j in 0..6 {
            value += w[j] * y[j];
            slope += u[j] * y[j];
        }
        (value, slope)
    }
}

/// Second derivatives of the generalised coordinates.
#[derive(Debug, Clone)]
pub struct Rates {
    /// Node accelerations [m/s²] relative to the bobbin (body) frame.
    pub acc: Vec<Vec3>,
    /// Body angular acceleration `Ω̇` [rad/s²].
    pub spin_accel: Real,
    /// A dynamic reel's `φ̈` [rad/s²] (0 under a prescribed law).
    pub reel_accel: Real,
}

impl Rates {
    /// Zeroed rates for `nodes` nodes.
    pub fn new(nodes: usize) -> Rates {
        Rates {
            acc: vec![Vec3::zeros(); nodes],
            spin_accel: 0.0,
            reel_accel: 0.0,
        }
    }

    /// The scalar degrees of freedom's accelerations `[Ω̇, φ̈]` [rad/s²].
    #[inline]
    pub fn scalar_accelerations(&self) -> [Real; SCALAR_UNKNOWNS] {
        [self.spin_accel, self.reel_accel]
    }

    /// Sets [`scalar_accelerations`](Self::scalar_accelerations).
    #[inline]
    pub fn set_scalar_accelerations(&mut self, [spin_accel, reel_accel]: [Real; SCALAR_UNKNOWNS]) {
        (self.spin_accel, self.reel_accel) = (spin_accel, reel_accel);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interpolants_are_exact_for_their_degrees() {
        // without the start's accelerations: exact for x = t⁴ − t
        let quartic = |t: Real| (t.powi(4) - t, 4.0 * t.powi(3) - 1.0, 12.0 * t * t);
        let (h, t0) = (0.3, 0.5);
        let (x0, v0, _) = quartic(t0);
        let (x1, v1, a1) = quartic(t0 + h);
        for s in [0.0, 0.3, 0.7, 1.0] {
            let (x, v, _) = quartic(t0 + s * h);
            let (xi, vi) = Hermite::at(h, s, false).of([x0, v0], 0.0, [x1, v1, a1]);
            assert!(
                (xi - x).abs() < 1e-14 && (vi - v).abs() < 1e-13,
                "{s}: {xi} {vi}"
            );
        }
        // x(t) = t⁵ − 2t³ + t (every node's x, y, z a multiple of it), on [0.5, 0.8]
        let x = |t: Real| t.powi(5) - 2.0 * t.powi(3) + t;
        let v = |t: Real| 5.0 * t.powi(4) - 6.0 * t * t + 1.0;
        let a = |t: Real| 20.0 * t.powi(3) - 12.0 * t;
        let at = |t: Real| {
            let mut state = State {
                pos: Components::zeros(3),
                vel: Components::zeros(3),
                spin_angle: x(t),
                spin_rate: v(t),
                reel_angle: -3.0 * x(t),
                reel_rate: -3.0 * v(t),
                work: Work::default(),
                control_impulse: 0.0,
                error: None,
            };
            let mut acc = Accelerations::new(3);
            for i in 0..3 {
                let f = Vec3::new(1.0, -2.0, 0.5) * (i as Real + 1.0);
                state.pos.set(i, f * x(t));
                state.vel.set(i, f * v(t));
                acc.acc.set(i, f * a(t));
            }
            acc.spin_accel = a(t);
            acc.reel_accel = -3.0 * a(t);
            (state, acc)
        };
        let (t0, t1) = (0.5, 0.8);
        let ((s0, a0), (s1, a1)) = (at(t0), at(t1));
        let mut between = s0.clone();
        let interpolate = |between: &mut State, s: Real, nodes: usize| {
            let start = Endpoint {
                state: &s0,
                acc: Some(&a0),
            };
            let end = Endpoint {
                state: &s1,
                acc: Some(&a1),
            };
            between.interpolate(start, end, (t1 - t0, s), nodes);
        };
        for s in [0.0, 0.25, 0.5, 0.9, 1.0] {
            interpolate(&mut between, s, 3);
            let (exact, _) = at(t0 + s * (t1 - t0));
            for i in 0..3 {
                assert!(
                    (between.pos.get(i) - exact.pos.get(i)).amax() < 1e-14,
                    "{s}"
                );
                assert!(
                    (between.vel.get(i) - exact.vel.get(i)).amax() < 1e-13,
                    "{s}"
                );
            }
            assert!((between.spin_angle - exact.spin_angle).abs() < 1e-14);
            assert!((between.spin_rate - exact.spin_rate).abs() < 1e-13);
            assert!((between.reel_angle - exact.reel_angle).abs() < 1e-13);
            assert!((between.reel_rate - exact.reel_rate).abs() < 1e-12);
        }
        // the nodes past `nodes` are left as they were, the others interpolated
        let marker = Vec3::new(7.0, -7.0, 7.0);
        between.pos.set(2, marker);
        between.vel.set(2, marker);
        let s = 0.25;
        interpolate(&mut between, s, 2);
        let (exact, _) = at(t0 + s * (t1 - t0));
        for i in 0..2 {
            assert!((between.pos.get(i) - exact.pos.get(i)).amax() < 1e-14);
        }
        assert_eq!((between.pos.get(2), between.vel.get(2)), (marker, marker));
    }
}
