//! The physical model of MODEL.md: typed, validated parameters and the
//! quantities derived from them once per run (§3), the state and its
//! right-hand side, and what a run reports of a state.
//!
//! Nothing here parses files or knows about output formats: a [`Model`] is
//! built from plain numbers (by `scenario` or by a test) and is then read-only.

pub mod bobbin;
pub mod cases;
pub mod dynamics;
pub mod energy;
pub mod expression;
pub mod forces;
pub mod jet;
pub mod links;
pub mod metrics;
pub mod stability;
pub mod state;

pub use bobbin::{
    BobbinKinematics, BobbinLaw, LawKind, PhiLaw, RateProfile, Reel, TORQUE_INPUTS, Winding,
};

use crate::math::{Real, Vec3};
use crate::model::expression::Expression;
use crate::model::forces::{Force, ForceJacobian};
use crate::model::state::{Components, Scalars, State};
use crate::names::named_enum;

named_enum! {
    /// How the boundary node is linked to the thread still on the bobbin (MODEL.md §5).
    pub enum Boundary {
        /// Link to the tangent point `Q` with the growing rest length (7)–(11); the default.
        Tangent = "tangent",
        /// The naive chord link (3), (4) to the next node on the bobbin, rest length `l0`.
        Chord = "chord",
    }
}

named_enum! {
    /// What happens to a node's velocity when it leaves the bobbin (MODEL.md §6).
    pub enum VelocityTurn {
        /// `v_i ← |v_i|·v_{i−1}/|v_{i−1}|` (12); the default.
        Follow = "follow",
        /// The velocity is kept as it is.
        None = "none",
    }
}

named_enum! {
    /// What a link carries (MODEL.md §5).
    pub enum Links {
        /// Tension and compression, `c·(ℓ − l0) + d·(Δv·e)` (3), (4); the paper's.
        Linear = "linear",
        /// No compression: a link whose tension would be negative carries nothing
        /// (a slack thread).
        TensionOnly = "tension_only",
    }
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

impl Thread {
    /// A thread of `length` [m], `linear_density` [kg/m], `nodes` nodes and
    /// link stiffness `stiffness` [N/m], with MODEL.md's defaults for the
    /// rest (the scenario keys' defaults; a test holds them equal): no tip
    /// mass, no damping, the tangent boundary, the velocity turn, linear
    /// links, `ε = 1e−9·l0`.
    pub fn new(length: Real, linear_density: Real, nodes: usize, stiffness: Real) -> Thread {
        Thread {
            length,
            linear_density,
            tip_mass: 0.0,
            nodes,
            stiffness,
            damping: 0.0,
            boundary: Boundary::Tangent,
            velocity_turn: VelocityTurn::Follow,
            links: Links::Linear,
            epsilon: Thread::default_epsilon(length, nodes),
        }
    }

    /// The default `ε` of MODEL.md §5: `1e−9·l0` [m].
    pub fn default_epsilon(length: Real, nodes: usize) -> Real {
        1e-9 * length / (nodes as Real - 1.0)
    }
}

/// The bobbin: radius, winding and rotation law `φ(t)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bobbin {
    /// Winding radius `r` [m]: the paper's single radius; with a pitch, the
    /// core's (the innermost turn's).
    pub radius: Real,
    /// Radial growth of the winding per turn [m] (0: the paper's single radius).
    pub pitch: Real,
    /// Rotation law.
    pub law: BobbinLaw,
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
    /// A spin-control torque `M_c` [N·m] on the body about the spin axis
    /// (`spacecraft.torque`: a motor's or thrusters'), an expression of
    /// [`CONTROL_INPUTS`] and the constants: `J_KA·Ω̇ = M + M_c`; `None`
    /// costs nothing.
    pub torque: Option<Expression>,
}

/// The names a spin-control torque may use, in this order: time [s], the
/// body's spin rate `Ω` [rad/s] and angle `ψ` [rad], the bobbin angle `φ`
/// [rad] and rate `φ̇` [rad/s].
pub const CONTROL_INPUTS: [&str; 5] = ["t", "spin_rate", "spin_angle", "phi", "phi_dot"];

impl Spacecraft {
    /// The spin-control torque [N·m] at time `t` [s], spin rate and angle
    /// `(Ω, ψ)` and bobbin `(φ, φ̇)`; 0 without one.
    #[inline(always)]
    pub fn control_torque(
        &self,
        t: Real,
        (spin_rate, spin_angle): (Real, Real),
        (phi, phi_dot): (Real, Real),
    ) -> Real {
        match &self.torque {
            Some(torque) => torque.eval(&[t, spin_rate, spin_angle, phi, phi_dot]),
            None => 0.0,
        }
    }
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
    /// The thread's geometry on the bobbin.
    pub winding: Winding,
    /// Angular node spacing on the bobbin `Δφ = L/(r·(n − 1))` [rad]; with a
    /// spiral, the first node's (on the outermost turn: the spacing grows
    /// inwards).
    pub delta_phi: Real,
    /// Each node's descent angle `(φ_i)_desc` [rad]: `(i − 1)·Δφ`; with a
    /// spiral, where `i − 1` spacings `l0` have been paid out.
    pub descent_angles: Vec<Real>,
    /// Each node's radius on the bobbin [m]: `r`; with a spiral, its turn's.
    pub node_radius: Vec<Real>,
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
    /// The wound thread's moment of inertia about the bobbin axis [kg·m²]
    /// with `D` nodes descended, at index `D`: `Σ_{i ≥ D} m_i·R_i²` over the
    /// nodes on the bobbin (0-based), each on its turn (`n + 1` entries).
    pub wound_inertia: Vec<Real>,
    /// The distributed forces on the descended nodes (none in the paper's cases).
    pub forces: Vec<Force>,
    /// Whether the root node leaves at full deployment and the thread flies free.
    pub release: bool,
    /// Whether the methods integrate the work of the energy account
    /// (`run.energy_account`; see [`energy`]).
    pub energy_account: bool,
}

/// The centrifugal pull at a spinning blade's root, `Ω0²·(tip + blade)`, in
/// its factors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpinPull {
    /// `Ω0²` [rad²/s²].
    pub spin_squared: Real,
    /// The tip mass's moment about the spin axis, `m_tip·(h + L)` [kg·m].
    pub tip_moment: Real,
    /// The thread's, `ρ_L·((h + L)² − h²)/2` [kg·m].
    pub blade_moment: Real,
}

impl SpinPull {
    /// The pull [N].
    pub fn pull(&self) -> Real {
        self.spin_squared * (self.tip_moment + self.blade_moment)
    }
}

impl Model {
    /// The spin control's torque [N·m] at time `t` [s] of a state or stage
    /// with `scalars` (its spin, and a dynamic reel's angle and rate, else
    /// the bobbin law's); 0 without one.
    #[inline]
    pub fn control_torque_at(&self, t: Real, scalars: &Scalars) -> Real {
        match &self.spacecraft {
            Some(sc) if sc.torque.is_some() => {
                let phase = dynamics::BobbinPhase::of_scalars(self, t, scalars);
                let spin = (scalars.spin_rate(), scalars.spin_angle());
                sc.control_torque(t, spin, phase.angle_and_rate())
            }
            _ => 0.0,
        }
    }

    /// Derives the discretisation from validated parameters.
    ///
    /// The caller (the scenario validator, or a test) guarantees `nodes ≥ 2`
    /// and positive length, radius and density.
    pub fn new(thread: Thread, bobbin: Bobbin, spacecraft: Option<Spacecraft>) -> Model {
        let n = thread.nodes;
        let segments = (n - 1) as Real;
        let l0 = thread.length / segments;
        let winding = Winding::new(bobbin.radius, bobbin.pitch, thread.length);
        let (delta_phi, descent_angles): (Real, Vec<Real>) = if bobbin.pitch == 0.0 {
            let delta_phi = thread.length / (bobbin.radius * segments);
            (delta_phi, (0..n).map(|i| i as Real * delta_phi).collect())
        } else {
            let angles: Vec<Real> = (0..n)
                .map(|i| winding.angle_of(thread.length * i as Real / segments))
                .collect();
            (angles[1], angles)
        };
        let node_radius: Vec<Real> = descent_angles.iter().map(|&a| winding.radius(a)).collect();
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
        let (descent_sin, descent_cos) = descent_angles.iter().map(|a| a.sin_cos()).unzip();
        let share = (0..n)
            .map(|i| if i == 0 || i == n - 1 { 0.5 * l0 } else { l0 })
            .collect();
        let mut wound_inertia = vec![0.0; n + 1];
        for i in (0..n).rev() {
            wound_inertia[i] = wound_inertia[i + 1] + mass[i] * node_radius[i] * node_radius[i];
        }
        Model {
            thread,
            bobbin,
            spacecraft,
            l0,
            winding,
            delta_phi,
            descent_angles,
            node_radius,
            mass,
            inv_mass,
            descent_cos,
            descent_sin,
            share,
            wound_inertia,
            forces: Vec::new(),
            release: false,
            energy_account: false,
        }
    }

    /// Number of nodes `n`.
    pub fn nodes(&self) -> usize {
        self.thread.nodes
    }

    /// The tangent point `Q = (0, 0, R(φ))` [m] at bobbin angle `phi` [rad]
    /// (`(0, 0, r)` at pitch 0).
    pub fn tangent_point(&self, phi: Real) -> Vec3 {
        Vec3::new(0.0, 0.0, self.winding.radius(phi))
    }

    /// Descent angle `(φ_i)_desc` [rad] of node `index` (0-based: the tip is
    /// 0): `(i − 1)·Δφ`, or on a spiral where `(i − 1)·l0` is paid out.
    #[inline(always)]
    pub fn descent_angle(&self, index: usize) -> Real {
        self.descent_angles[index]
    }

    /// The thread paid out [m] at bobbin angle `phi` [rad]: `r·φ`, or
    /// `s(φ) = ∫ R dφ` on a spiral.
    pub fn paid_out(&self, phi: Real) -> Real {
        self.winding.paid_out_between(0.0, phi)
    }

    /// The fastest pay-out [m/s]: the outermost radius at the law's largest rate.
    pub fn max_payout_speed(&self) -> Real {
        self.winding.outer_radius * self.bobbin.law.max_rate()
    }

    /// Number of descended nodes `D` at bobbin angle `phi` (MODEL.md §4, criterion (1)):
    /// the nodes `1..D` with `φ ≥ (i − 1)·Δφ`, at least 1 and at most
    /// [`max_descended`](Self::max_descended).
    pub fn descended_at(&self, phi: Real) -> usize {
        self.descended_since(1, phi)
    }

    /// [`descended_at`](Self::descended_at) when `already` nodes are known to
    /// have left (the groups only grow): O(nodes that leave), not O(n).
    pub fn descended_since(&self, already: usize, phi: Real) -> usize {
        let mut descended = already.max(1);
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

    /// The bobbin angle `φ` [rad] and rate `φ̇` [rad/s] of `state` at time
    /// `t` [s]: the law's, or a dynamic reel's state.
    #[inline]
    pub fn bobbin_at(&self, t: Real, state: &State) -> (Real, Real) {
        self.bobbin_of(t, &state.scalars())
    }

    /// [`bobbin_at`](Self::bobbin_at) of a state whose scalars are `scalars`.
    pub fn bobbin_of(&self, t: Real, scalars: &Scalars) -> (Real, Real) {
        if self.bobbin.law.reel().is_some() {
            scalars.reel()
        } else {
            let k = self.bobbin.law.kinematics(t);
            (k.phi, k.phi_dot)
        }
    }

    /// Position [m] and velocity [m/s] of a node carried by the bobbin at time `t` (2).
    pub fn on_bobbin(&self, index: usize, t: Real) -> (Vec3, Vec3) {
        let k = self.bobbin.law.kinematics(t);
        self.on_bobbin_at(index, (k.phi, k.phi_dot))
    }

    /// Position [m] and velocity [m/s] (2) of a node carried by the bobbin
    /// at angle and rate `(phi, phi_dot)` [rad, rad/s] (a dynamic reel's
    /// wound nodes turn with it).
    pub fn on_bobbin_at(&self, index: usize, (phi, phi_dot): (Real, Real)) -> (Vec3, Vec3) {
        self.wound_at(index, phi_dot, phi.sin_cos())
    }

    /// Sets nodes `descended..` (0-based) to their places on the bobbin at
    /// angle and rate `(phi, phi_dot)` [rad, rad/s], as
    /// [`on_bobbin_at`](Self::on_bobbin_at) with one sine and cosine for all.
    pub fn place_wound(
        &self,
        descended: usize,
        (phi, phi_dot): (Real, Real),
        pos: &mut Components,
        vel: &mut Components,
    ) {
        let phase = phi.sin_cos();
        for i in descended..self.nodes() {
            let (p, v) = self.wound_at(i, phi_dot, phase);
            pos.set(i, p);
            vel.set(i, v);
        }
    }

    /// Node `index`'s position [m] and velocity [m/s] on the bobbin turning
    /// at `phi_dot` [rad/s], its angle's `(sin φ, cos φ)` given: `θ = φ −
    /// (φ_i)_desc` by the angle-difference identity, as the right-hand side
    /// takes it.
    #[inline(always)]
    fn wound_at(
        &self,
        index: usize,
        phi_dot: Real,
        (sin_phi, cos_phi): (Real, Real),
    ) -> (Vec3, Vec3) {
        let (cd, sd) = (self.descent_cos[index], self.descent_sin[index]);
        let c = cos_phi * cd + sin_phi * sd;
        let s = sin_phi * cd - cos_phi * sd;
        let r = self.node_radius[index];
        (
            Vec3::new(r * s, 0.0, r * c),
            Vec3::new(r * phi_dot * c, 0.0, -r * phi_dot * s),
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

    /// The summed isotropic resistance per length [N·s/m²] of the force
    /// terms ([`ForceJacobian::Damping`]; 0 without): each free node's
    /// velocity decays at this times `share_i/m_i`.
    pub fn damping_per_length(&self) -> Real {
        self.forces
            .iter()
            .map(|f| match f.jacobian() {
                ForceJacobian::Damping { per_length } => per_length,
                ForceJacobian::Zero | ForceJacobian::Omitted { .. } => 0.0,
            })
            .sum()
    }

    /// The scene's force scale [N]: the largest of the tension that holds
    /// a straight blade spinning at `Ω0` ([`Model::spin_pull`]), the
    /// bobbin's pull on a node as it turns at its fastest
    /// ([`Model::bobbin_pull`]), and the external forces' bounds over the
    /// thread ([`Force::bound`]; `end_time` [s] the run's, if given). What
    /// the links' round-off is measured against.
    pub fn force_scale(&self, end_time: Option<Real>) -> Real {
        self.forces
            .iter()
            .map(|f| f.bound(self, end_time))
            .fold(self.spin_pull().max(self.bobbin_pull()), Real::max)
    }

    /// The tension at the root of a straight blade spinning at `Ω0` [N]:
    /// `Ω0²·(m_tip·(h + L) + ρ_L·((h + L)² − h²)/2)`; 0 without a spacecraft.
    pub fn spin_pull(&self) -> Real {
        self.spin_pull_factors().map_or(0.0, |f| f.pull())
    }

    /// The factors of [`Model::spin_pull`], `None` without a spacecraft.
    pub fn spin_pull_factors(&self) -> Option<SpinPull> {
        let th = &self.thread;
        self.spacecraft.as_ref().map(|sc| {
            let outer = sc.hub_offset + th.length;
            SpinPull {
                spin_squared: sc.spin_rate.powi(2),
                tip_moment: th.tip_mass * outer,
                blade_moment: th.linear_density * (outer.powi(2) - sc.hub_offset.powi(2)) / 2.0,
            }
        })
    }

    /// The bobbin's centripetal pull on its heaviest node at the outer
    /// radius and the law's fastest rate [N].
    pub fn bobbin_pull(&self) -> Real {
        let node = self.mass.iter().copied().fold(0.0, Real::max);
        node * self.winding.outer_radius * self.bobbin.law.max_rate().powi(2)
    }

    /// Total thread mass `ρ_L·L` plus the tip mass [kg].
    pub fn total_mass(&self) -> Real {
        self.mass.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use crate::model::cases;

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
