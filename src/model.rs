//! The physical model of MODEL.md: typed, validated parameters and the
//! quantities derived from them once per run (§3).
//!
//! Nothing here parses files or knows about output formats: a [`Model`] is
//! built from plain numbers (by `scenario` or by a test) and is then read-only.

use crate::math::{Real, Vec3};
use crate::scene::{Expression, Force};

/// How the boundary node is linked to the thread still on the bobbin (MODEL.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Boundary {
    /// Link to the tangent point `Q` with the growing rest length (7)–(11); the default.
    Tangent,
    /// The naive chord link (3), (4) to the next node on the bobbin, rest length `l0`.
    Chord,
}

/// What happens to a node's velocity when it leaves the bobbin (MODEL.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VelocityTurn {
    /// `v_i ← |v_i|·v_{i−1}/|v_{i−1}|` (12); the default.
    Follow,
    /// The velocity is kept as it is.
    None,
}

/// What a link carries (MODEL.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Links {
    /// Tension and compression, `c·(ℓ − l0) + d·(Δv·e)` (3), (4); the paper's.
    Linear,
    /// No compression: a link whose tension would be negative carries nothing
    /// (a slack thread).
    TensionOnly,
}

/// The thread and its discretisation inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Thread {
    /// Thread length `L` [m].
    pub length: Real,
    /// Linear density `ρ_L` [kg/m].
    pub linear_density: Real,
    /// Tip mass `m_k` carried by node 1 [kg].
    pub tip_mass: Real,
    /// Number of nodes `n` (≥ 2).
    pub nodes: usize,
    /// Link stiffness `c` [N/m].
    pub stiffness: Real,
    /// Link damping `d` [N·s/m].
    pub damping: Real,
    /// Boundary-node link model.
    pub boundary: Boundary,
    /// Velocity turn at descent.
    pub velocity_turn: VelocityTurn,
    /// What the links carry.
    pub links: Links,
    /// Distance `ε` [m] under which the boundary link direction is set to `(−1, 0, 0)` (11).
    pub epsilon: Real,
}

/// The bobbin: radius and rotation law `φ(t)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bobbin {
    /// Winding radius `r` [m].
    pub radius: Real,
    /// Rotation law.
    pub law: BobbinLaw,
}

/// The bobbin's rotation law `φ(t)`: continuous, non-decreasing, `φ(0) = 0`.
#[derive(Debug, Clone, PartialEq)]
pub enum BobbinLaw {
    /// `φ = rate·t`, `rate` [rad/s] ≥ 0.
    Constant { rate: Real },
    /// `φ̇` rising linearly from 0 to `rate` [rad/s] over `ramp_time` [s], then constant.
    Ramp { rate: Real, ramp_time: Real },
    /// `φ̇` interpolated linearly in a table, `φ` its exact integral.
    Profile(RateProfile),
    /// `φ(t)` an expression; `φ̇`, `φ̈` its symbolic derivatives (by `exmex`).
    Expression(Box<PhiLaw>),
}

/// A table of bobbin rates: `φ̇` linear between the points, held after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct RateProfile {
    /// Times [s], from 0, increasing.
    pub times: Vec<Real>,
    /// Rates [rad/s] ≥ 0 at those times.
    pub rates: Vec<Real>,
    /// `φ` [rad] at those times.
    phis: Vec<Real>,
}

impl RateProfile {
    /// The profile through `(times[k], rates[k])` (validated by the caller:
    /// `times[0] = 0`, increasing, rates finite and ≥ 0).
    pub fn new(times: Vec<Real>, rates: Vec<Real>) -> RateProfile {
        let mut phis = vec![0.0];
        for k in 1..times.len() {
            let dt = times[k] - times[k - 1];
            phis.push(phis[k - 1] + 0.5 * (rates[k - 1] + rates[k]) * dt);
        }
        RateProfile { times, rates, phis }
    }

    /// The segment holding `t` (`None`: after the last point).
    fn segment(&self, t: Real) -> Option<usize> {
        let k = self.times.partition_point(|&tk| tk <= t);
        (k < self.times.len()).then(|| k.max(1) - 1)
    }
}

/// `φ(t)` given as an expression, with its derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct PhiLaw {
    pub phi: Expression,
    pub phi_dot: Expression,
    pub phi_ddot: Expression,
    /// The largest `φ̇` [rad/s] over the run (sampled at validation).
    pub max_rate: Real,
}

/// `φ`, `φ̇`, `φ̈` at one instant [rad, rad/s, rad/s²].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BobbinKinematics {
    pub phi: Real,
    pub phi_dot: Real,
    pub phi_ddot: Real,
}

impl BobbinLaw {
    /// The law's angle and its derivatives at time `t` [s].
    #[inline(always)]
    pub fn kinematics(&self, t: Real) -> BobbinKinematics {
        match self {
            BobbinLaw::Constant { rate } => BobbinKinematics {
                phi: rate * t,
                phi_dot: *rate,
                phi_ddot: 0.0,
            },
            BobbinLaw::Ramp { rate, ramp_time } => {
                if t < *ramp_time {
                    let a = rate / ramp_time;
                    BobbinKinematics {
                        phi: 0.5 * a * t * t,
                        phi_dot: a * t,
                        phi_ddot: a,
                    }
                } else {
                    BobbinKinematics {
                        phi: rate * (t - 0.5 * ramp_time),
                        phi_dot: *rate,
                        phi_ddot: 0.0,
                    }
                }
            }
            BobbinLaw::Profile(p) => match p.segment(t) {
                Some(k) => {
                    let slope = (p.rates[k + 1] - p.rates[k]) / (p.times[k + 1] - p.times[k]);
                    let tau = t - p.times[k];
                    BobbinKinematics {
                        phi: p.phis[k] + p.rates[k] * tau + 0.5 * slope * tau * tau,
                        phi_dot: p.rates[k] + slope * tau,
                        phi_ddot: slope,
                    }
                }
                None => {
                    let last = p.times.len() - 1;
                    BobbinKinematics {
                        phi: p.phis[last] + p.rates[last] * (t - p.times[last]),
                        phi_dot: p.rates[last],
                        phi_ddot: 0.0,
                    }
                }
            },
            BobbinLaw::Expression(e) => BobbinKinematics {
                phi: e.phi.eval(&[t]),
                phi_dot: e.phi_dot.eval(&[t]),
                phi_ddot: e.phi_ddot.eval(&[t]),
            },
        }
    }

    /// The first time [s] at which `φ(t) = angle` (≥ 0), or `None` if it is never reached.
    pub fn time_of_angle(&self, angle: Real) -> Option<Real> {
        if angle <= 0.0 {
            return Some(0.0);
        }
        match self {
            BobbinLaw::Constant { rate } => (*rate > 0.0).then(|| angle / rate),
            BobbinLaw::Ramp { rate, ramp_time } => {
                let ramped = 0.5 * rate * ramp_time;
                if angle <= ramped {
                    Some((2.0 * angle * ramp_time / rate).sqrt())
                } else {
                    (*rate > 0.0).then(|| ramp_time + (angle - ramped) / rate)
                }
            }
            BobbinLaw::Profile(p) => {
                for k in 0..p.times.len() - 1 {
                    if p.phis[k + 1] >= angle {
                        let slope = (p.rates[k + 1] - p.rates[k]) / (p.times[k + 1] - p.times[k]);
                        let rest = angle - p.phis[k];
                        let r0 = p.rates[k];
                        // φ_k + r0·τ + slope·τ²/2 = angle, in the stable form
                        let tau =
                            2.0 * rest / (r0 + (r0 * r0 + 2.0 * slope * rest).max(0.0).sqrt());
                        return Some(p.times[k] + tau);
                    }
                }
                let last = p.times.len() - 1;
                (p.rates[last] > 0.0)
                    .then(|| p.times[last] + (angle - p.phis[last]) / p.rates[last])
            }
            BobbinLaw::Expression(e) => {
                // φ is non-decreasing (checked at validation): bracket, then bisect
                let phi = |t: Real| e.phi.eval(&[t]);
                let mut hi = 1.0;
                while phi(hi) < angle || phi(hi).is_nan() {
                    hi *= 2.0;
                    if hi > 1e12 {
                        return None;
                    }
                }
                let mut lo = 0.0;
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if phi(mid) >= angle {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                    if hi - lo <= 1e-15 * hi {
                        break;
                    }
                }
                Some(hi)
            }
        }
    }

    /// The largest `|φ̇|` [rad/s] the law reaches.
    pub fn max_rate(&self) -> Real {
        match self {
            BobbinLaw::Constant { rate } | BobbinLaw::Ramp { rate, .. } => rate.abs(),
            BobbinLaw::Profile(p) => p.rates.iter().copied().fold(0.0, Real::max),
            BobbinLaw::Expression(e) => e.max_rate,
        }
    }

    /// The scenario name of the law.
    pub fn name(&self) -> &'static str {
        match self {
            BobbinLaw::Constant { .. } => "constant",
            BobbinLaw::Ramp { .. } => "ramp",
            BobbinLaw::Profile(_) => "profile",
            BobbinLaw::Expression(_) => "expression",
        }
    }
}

/// Which rotating-frame terms (14) act on the descended nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameTerms {
    pub centrifugal: bool,
    pub coriolis: bool,
    pub euler: bool,
}

impl FrameTerms {
    /// All three: the model.
    pub const ALL: FrameTerms = FrameTerms {
        centrifugal: true,
        coriolis: true,
        euler: true,
    };

    /// The terms as factors (1 on, 0 off): centrifugal, Coriolis, Euler.
    #[inline(always)]
    pub fn factors(&self) -> (Real, Real, Real) {
        let f = |on: bool| if on { 1.0 } else { 0.0 };
        (f(self.centrifugal), f(self.coriolis), f(self.euler))
    }
}

/// The spinning two-blade spacecraft of MODEL.md §8.
#[derive(Debug, Clone, PartialEq)]
pub struct Spacecraft {
    /// Body moment of inertia about the spin axis `J_KA` [kg·m²].
    pub inertia: Real,
    /// Initial spin rate `Ω0` [rad/s].
    pub spin_rate: Real,
    /// Distance from the spin axis to the bobbin axis `L0` [m].
    pub hub_offset: Real,
    /// Number of blades deploying symmetrically (the paper: 2).
    pub blades: u32,
    /// The rotating-frame terms switched on (all, for the model).
    pub terms: FrameTerms,
}

/// All physical parameters of one run, with the quantities derived from them
/// (MODEL.md §3, §4). Built once, then read-only.
#[derive(Debug, Clone)]
pub struct Model {
    pub thread: Thread,
    pub bobbin: Bobbin,
    pub spacecraft: Option<Spacecraft>,
    /// Nominal spacing `l0 = L/(n − 1)` [m].
    pub l0: Real,
    /// Angular node spacing on the bobbin `Δφ = L/(r·(n − 1))` [rad].
    pub delta_phi: Real,
    /// Node masses `m_i` [kg], node 1 (the tip) first (6).
    pub mass: Vec<Real>,
    /// `1/m_i` [1/kg].
    pub inv_mass: Vec<Real>,
    /// `cos((i − 1)·Δφ)` of each node's descent angle.
    pub descent_cos: Vec<Real>,
    /// `sin((i − 1)·Δφ)` of each node's descent angle.
    pub descent_sin: Vec<Real>,
    /// Each node's length of thread [m] for distributed forces: `l0/2` at the
    /// tip and the root, `l0` between.
    pub share: Vec<Real>,
    /// The distributed forces on the descended nodes (none in the paper's cases).
    pub forces: Vec<Force>,
    /// Whether the root node leaves at full deployment and the thread flies free.
    pub release: bool,
}

impl Model {
    /// Derives the discretisation from validated parameters.
    ///
    /// The caller (the scenario validator, or a test) guarantees `nodes ≥ 2`
    /// and positive length, radius and density.
    pub fn new(thread: Thread, bobbin: Bobbin, spacecraft: Option<Spacecraft>) -> Model {
        let n = thread.nodes;
        let segments = (n - 1) as Real;
        let l0 = thread.length / segments;
        let delta_phi = thread.length / (bobbin.radius * segments);
        let segment_mass = thread.linear_density * l0;
        let mass: Vec<Real> = (0..n)
            .map(|i| {
                if i == 0 {
                    segment_mass / 2.0 + thread.tip_mass
                } else if i == n - 1 {
                    segment_mass / 2.0
                } else {
                    segment_mass
                }
            })
            .collect();
        let inv_mass = mass.iter().map(|m| 1.0 / m).collect();
        let (descent_sin, descent_cos) = (0..n).map(|i| (i as Real * delta_phi).sin_cos()).unzip();
        let share = (0..n)
            .map(|i| if i == 0 || i == n - 1 { 0.5 * l0 } else { l0 })
            .collect();
        Model {
            thread,
            bobbin,
            spacecraft,
            l0,
            delta_phi,
            mass,
            inv_mass,
            descent_cos,
            descent_sin,
            share,
            forces: Vec::new(),
            release: false,
        }
    }

    /// Number of nodes `n`.
    pub fn nodes(&self) -> usize {
        self.thread.nodes
    }

    /// The tangent point `Q = (0, 0, r)` [m].
    pub fn tangent_point(&self) -> Vec3 {
        Vec3::new(0.0, 0.0, self.bobbin.radius)
    }

    /// Descent angle `(φ_i)_desc = (i − 1)·Δφ` [rad] of node `index` (0-based: the tip is 0).
    pub fn descent_angle(&self, index: usize) -> Real {
        index as Real * self.delta_phi
    }

    /// Number of descended nodes `D` at bobbin angle `phi` (MODEL.md §4, criterion (1)):
    /// the nodes `1..D` with `φ ≥ (i − 1)·Δφ`, at least 1 and at most
    /// [`max_descended`](Self::max_descended).
    pub fn descended_at(&self, phi: Real) -> usize {
        let mut descended = 1;
        while descended < self.max_descended() && phi >= self.descent_angle(descended) {
            descended += 1;
        }
        descended
    }

    /// The most nodes that ever leave: `n − 1` (node `n` never leaves), or
    /// `n` when the thread is released at full deployment.
    pub fn max_descended(&self) -> usize {
        if self.release {
            self.nodes()
        } else {
            self.nodes() - 1
        }
    }

    /// Whether the thread has left the bobbin altogether (`D = n`, released).
    pub fn is_released(&self, descended: usize) -> bool {
        descended == self.nodes()
    }

    /// Bobbin angle [rad] at which the thread is fully paid out, `(n − 1)·Δφ`.
    pub fn full_deployment_angle(&self) -> Real {
        self.descent_angle(self.nodes() - 1)
    }

    /// Time [s] of full deployment under the bobbin law, if it is ever reached.
    pub fn full_deployment_time(&self) -> Option<Real> {
        self.bobbin.law.time_of_angle(self.full_deployment_angle())
    }

    /// Position [m] and velocity [m/s] of a node carried by the bobbin at time `t` (2).
    pub fn on_bobbin(&self, index: usize, t: Real) -> (Vec3, Vec3) {
        let k = self.bobbin.law.kinematics(t);
        let r = self.bobbin.radius;
        let theta = k.phi - self.descent_angle(index);
        let (s, c) = theta.sin_cos();
        (
            Vec3::new(r * s, 0.0, r * c),
            Vec3::new(r * k.phi_dot * c, 0.0, -r * k.phi_dot * s),
        )
    }

    /// The smallest mass [kg] of a node that can ever move freely (nodes `1..n−1`;
    /// node `n` never leaves, so its mass never enters the dynamics).
    pub fn smallest_free_mass(&self) -> Real {
        self.mass[..self.nodes() - 1]
            .iter()
            .copied()
            .fold(Real::INFINITY, Real::min)
    }

    /// The summed coefficient [N·s/m²] of the `linear_drag` forces (0 without).
    pub fn linear_drag(&self) -> Real {
        self.forces
            .iter()
            .map(|f| match f {
                Force::LinearDrag { coefficient } => *coefficient,
                _ => 0.0,
            })
            .sum()
    }

    /// Total thread mass `ρ_L·L` plus the tip mass [kg].
    pub fn total_mass(&self) -> Real {
        self.mass.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use crate::cases;

    #[test]
    fn masses_sum_to_thread_plus_tip() {
        let m = cases::paper_heliogyro(20, 1e7, 1e-3);
        let expected = 0.000735 * 5.0 + 0.0005;
        assert!((m.total_mass() - expected).abs() < 1e-15);
        assert!((m.delta_phi - 5.0 / (0.01 * 19.0)).abs() < 1e-12);
        assert!((m.smallest_free_mass() - 0.000735 * 5.0 / 19.0).abs() < 1e-18);
    }

    #[test]
    fn descent_criterion_counts_nodes_with_phi_at_or_past_their_angle() {
        let m = cases::paper_heliogyro(5, 1e7, 1e-3);
        assert_eq!(m.descended_at(0.0), 1);
        assert_eq!(m.descended_at(m.delta_phi * 0.999), 1);
        assert_eq!(m.descended_at(m.delta_phi), 2);
        assert_eq!(m.descended_at(3.5 * m.delta_phi), 4);
        // node n never leaves, even past full deployment
        assert_eq!(m.descended_at(10.0 * m.delta_phi), 4);
    }
}
