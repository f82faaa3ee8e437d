//! The physical model of MODEL.md: typed, validated parameters and the
//! quantities derived from them once per run (§3).
//!
//! Nothing here parses files or knows about output formats: a [`Model`] is
//! built from plain numbers (by `scenario` or by a test) and is then read-only.

use crate::math::{Real, Vec3};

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

/// The bobbin's rotation law `φ(t)`, continuous, with `φ(0) = 0`.
#[derive(Debug, Clone, PartialEq)]
pub enum BobbinLaw {
    /// `φ = rate·t`, `rate` [rad/s] ≥ 0.
    Constant { rate: Real },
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
        match *self {
            BobbinLaw::Constant { rate } => BobbinKinematics {
                phi: rate * t,
                phi_dot: rate,
                phi_ddot: 0.0,
            },
        }
    }

    /// The first time [s] at which `φ(t) = angle`, or `None` if it is never reached.
    pub fn time_of_angle(&self, angle: Real) -> Option<Real> {
        match *self {
            BobbinLaw::Constant { rate } if rate > 0.0 => Some(angle / rate),
            BobbinLaw::Constant { .. } => (angle <= 0.0).then_some(0.0),
        }
    }

    /// The largest `|φ̇|` [rad/s] the law reaches.
    pub fn max_rate(&self) -> Real {
        match *self {
            BobbinLaw::Constant { rate } => rate.abs(),
        }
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
    /// the nodes `1..D` with `φ ≥ (i − 1)·Δφ`, at least 1 and at most `n − 1`
    /// (node `n` never leaves).
    pub fn descended_at(&self, phi: Real) -> usize {
        let mut descended = 1;
        while descended < self.nodes() - 1 && phi >= self.descent_angle(descended) {
            descended += 1;
        }
        descended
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
