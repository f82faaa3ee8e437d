//! The right-hand side of the equations of motion (MODEL.md §5, §8): a pure
//! function of `(t, state, groups, model)` writing into a caller's buffer,
//! and beside it the parts of its Jacobian that the implicit methods need.
//! No allocation, no I/O, no logging.

use crate::math::{Isa, Mat3, Real, Vec3, cross_z};
use crate::model::links::{
    BoundaryEnds, BoundaryLink, LinkJacobian, boundary_link, boundary_link_jacobian,
    boundary_reel_torque, inner_link_forces, inner_link_jacobian,
};
use crate::model::state::{Components, Rates, SCALAR_UNKNOWNS, Scalars, State};
use crate::model::{BobbinKinematics, Model, Reel, Spacecraft};

/// Position [m] of a point relative to the spin axis, `ρ = (x + L0, y, z)`.
#[inline(always)]
pub fn from_spin_axis(sc: &Spacecraft, p: &Vec3) -> Vec3 {
    Vec3::new(p.x + sc.hub_offset, p.y, p.z)
}

/// Velocity [m/s] in the inertial frame of a point at `p` [m] moving at `v`
/// [m/s] in the body frame spinning at `spin_rate` [rad/s]: `v + Ω ẑ × ρ`.
#[inline(always)]
pub fn inertial_velocity(sc: &Spacecraft, p: &Vec3, v: &Vec3, spin_rate: Real) -> Vec3 {
    let rho = from_spin_axis(sc, p);
    Vec3::new(v.x - spin_rate * rho.y, v.y + spin_rate * rho.x, v.z)
}

/// Body angular acceleration `Ω̇ = M/J_KA` (15), (16) from the boundary link
/// (the spin control's share, `M_c/J_KA`, is added where there is one).
#[inline(always)]
pub fn spin_acceleration(sc: &Spacecraft, link: &BoundaryLink) -> Real {
    let torque = sc.blades as Real * cross_z(&from_spin_axis(sc, &link.anchor), &(-link.force));
    torque / sc.inertia
}

/// What the right-hand side needs of the bobbin law at one time: `φ`, `φ̇`,
/// `φ̈` and `sin φ`, `cos φ` (RK4's two middle stages share one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BobbinPhase {
    pub kinematics: BobbinKinematics,
    pub sin_phi: Real,
    pub cos_phi: Real,
}

impl BobbinPhase {
    /// The phase of `model`'s bobbin at time `t` [s].
    #[inline]
    pub fn at(model: &Model, t: Real) -> BobbinPhase {
        let kinematics = model.bobbin.law.kinematics(t);
        let (sin_phi, cos_phi) = kinematics.phi.sin_cos();
        BobbinPhase {
            kinematics,
            sin_phi,
            cos_phi,
        }
    }

    /// `(φ, φ̇)` [rad, rad/s].
    #[inline]
    pub fn angle_and_rate(&self) -> (Real, Real) {
        (self.kinematics.phi, self.kinematics.phi_dot)
    }

    /// The phase of a dynamic reel at angle `phi` [rad] and rate `phi_dot`
    /// [rad/s] (its `φ̈` is the right-hand side's to find).
    #[inline]
    pub fn of_reel(phi: Real, phi_dot: Real) -> BobbinPhase {
        let (sin_phi, cos_phi) = phi.sin_cos();
        BobbinPhase {
            kinematics: BobbinKinematics {
                phi,
                phi_dot,
                phi_ddot: 0.0,
            },
            sin_phi,
            cos_phi,
        }
    }

    /// The phase at time `t` [s] of a state whose scalars are `scalars`: a
    /// dynamic reel's own angle and rate, else the law's.
    #[inline]
    pub fn of_scalars(model: &Model, t: Real, scalars: &Scalars) -> BobbinPhase {
        if model.bobbin.law.reel().is_some() {
            let (phi, phi_dot) = scalars.reel();
            BobbinPhase::of_reel(phi, phi_dot)
        } else {
            BobbinPhase::at(model, t)
        }
    }

    /// A stage's phase: a dynamic reel's from the stage's `scalars`, else
    /// `prescribed` (the law's at the stage's time, evaluated once for the
    /// stages that share it).
    #[inline]
    pub fn of_stage(model: &Model, prescribed: &BobbinPhase, scalars: &Scalars) -> BobbinPhase {
        if model.bobbin.law.reel().is_some() {
            let (phi, phi_dot) = scalars.reel();
            BobbinPhase::of_reel(phi, phi_dot)
        } else {
            *prescribed
        }
    }
}

/// A dynamic reel's `φ̈` [rad/s²]: `(τ + Q)/(I + I_w)`, with `descended`
/// nodes off (the rest wound, each on its turn), the boundary link `link`
/// between `ends` at bobbin angle `phi` [rad] and rate `phi_dot` [rad/s].
#[inline(always)]
pub fn reel_acceleration(
    model: &Model,
    reel: &Reel,
    t: Real,
    descended: usize,
    (phi, phi_dot): (Real, Real),
    ends: &BoundaryEnds,
    link: &BoundaryLink,
) -> Real {
    let torque = reel.torque.eval(&[t, phi, phi_dot, link.tension]);
    let from_link = boundary_reel_torque(model, descended, phi, ends, link);
    (torque + from_link) / (reel.inertia + model.wound_inertia[descended])
}

/// The node accelerations [m/s²] relative to the bobbin (body) frame,
/// component by component, the body's `Ω̇` [rad/s²], and the right-hand
/// side's scratch.
#[derive(Debug, Clone)]
pub struct Accelerations {
    pub acc: Components,
    pub spin_accel: Real,
    /// A dynamic reel's `φ̈` [rad/s²] (0 under a prescribed law).
    pub reel_accel: Real,
    /// The inner links' forces [N] on their first node.
    link_force: Components,
}

impl Accelerations {
    /// Zeroed accelerations for `nodes` nodes.
    pub fn new(nodes: usize) -> Accelerations {
        Accelerations {
            acc: Components::zeros(nodes),
            spin_accel: 0.0,
            reel_accel: 0.0,
            link_force: Components::zeros(nodes),
        }
    }

    /// The accelerations of the scalar degrees of freedom, `[Ω̇, φ̈]`
    /// [rad/s²] ([`Scalars::rates`]).
    #[inline]
    pub fn scalar_accelerations(&self) -> [Real; SCALAR_UNKNOWNS] {
        [self.spin_accel, self.reel_accel]
    }
}

/// Writes the accelerations of every node and of the body at time `t` (the
/// bobbin at `phase`), with the groups frozen at `descended` nodes off the
/// bobbin (MODEL.md §4), from positions and velocities stored component by
/// component.
///
/// `SPINNING` selects the rotating body frame of §8 (inertial forces (14) and the
/// body equation (16)); it must be `model.spacecraft.is_some()`. As a const
/// parameter it removes the spacecraft terms from the fixed-frame loop entirely.
/// Each group is a loop of its own over its range of nodes: no branch on the
/// group inside a loop.
///
/// Compiled for each instruction set of [`Isa`]; `isa` chooses.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn accelerations<const SPINNING: bool>(
    isa: Isa,
    model: &Model,
    t: Real,
    phase: &BobbinPhase,
    descended: usize,
    pos: &Components,
    vel: &Components,
    scalars: &Scalars,
    out: &mut Accelerations,
) {
    #[cfg(target_arch = "x86_64")]
    if isa.avx() {
        // SAFETY: an `Isa` with AVX is only made where the machine has it.
        unsafe {
            accelerations_avx::<SPINNING>(model, t, phase, descended, pos, vel, scalars, out)
        };
        return;
    }
    let _ = isa;
    rhs::<SPINNING>(model, t, phase, descended, pos, vel, scalars, out);
}

/// [`accelerations`] compiled with AVX (call it through [`accelerations`],
/// which does so only where the machine has AVX).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[allow(clippy::too_many_arguments)]
fn accelerations_avx<const SPINNING: bool>(
    model: &Model,
    t: Real,
    phase: &BobbinPhase,
    descended: usize,
    pos: &Components,
    vel: &Components,
    scalars: &Scalars,
    out: &mut Accelerations,
) {
    rhs::<SPINNING>(model, t, phase, descended, pos, vel, scalars, out);
}

/// The body of [`accelerations`], inlined into each instruction set's copy.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn rhs<const SPINNING: bool>(
    model: &Model,
    t: Real,
    phase: &BobbinPhase,
    descended: usize,
    pos: &Components,
    vel: &Components,
    scalars: &Scalars,
    out: &mut Accelerations,
) {
    let spin_rate = scalars.spin_rate();
    let n = model.nodes();
    let k = &phase.kinematics;
    // The boundary link and the body's Ω̇ first: the frame's terms wait on
    // them, and their latency (two divisions and a square root in a chain)
    // then overlaps the links' loop; a dynamic reel's φ̈ waits on it too.
    // Links between descended nodes (3), (4): each computed once, applied
    // to both ends (node i gets −f_{i−1} + f_i, summed from zero in that order).
    let b = descended - 1;
    let ends = BoundaryEnds::of_components(descended, pos, vel);
    let boundary = boundary_link(model, descended, k.phi, k.phi_dot, &ends);
    let spin_accel = match &model.spacecraft {
        Some(sc) if SPINNING => {
            let blades = spin_acceleration(sc, &boundary);
            match &sc.torque {
                None => blades,
                Some(_) => {
                    let spin = (spin_rate, scalars.spin_angle());
                    blades + sc.control_torque(t, spin, (k.phi, k.phi_dot)) / sc.inertia
                }
            }
        }
        _ => 0.0,
    };

    let (phi_ddot, reel_accel) = match model.bobbin.law.reel() {
        Some(reel) => {
            let a = reel_acceleration(
                model,
                reel,
                t,
                descended,
                (k.phi, k.phi_dot),
                &ends,
                &boundary,
            );
            (a, a)
        }
        None => (k.phi_ddot, 0.0),
    };
    out.reel_accel = reel_accel;

    let radius = &model.node_radius[..n];
    let acc = &mut out.acc;
    // On the bobbin (2): θ_i = φ − (i−1)·Δφ, by the angle-difference identity so
    // that only one sin/cos is evaluated per time.
    let (s_phi, c_phi) = (phase.sin_phi, phase.cos_phi);
    let centripetal = k.phi_dot * k.phi_dot;
    let (descent_cos, descent_sin) = (&model.descent_cos[..n], &model.descent_sin[..n]);
    let (ax, ay, az) = acc.xyz_mut();
    for i in descended..n {
        let (cd, sd) = (descent_cos[i], descent_sin[i]);
        let cos_theta = c_phi * cd + s_phi * sd;
        let sin_theta = s_phi * cd - c_phi * sd;
        let r = radius[i];
        ax[i] = r * (phi_ddot * cos_theta - centripetal * sin_theta);
        ay[i] = 0.0;
        az[i] = r * (-phi_ddot * sin_theta - centripetal * cos_theta);
    }
    inner_link_forces(model, b, pos, vel, &mut out.link_force);
    let f = &out.link_force;
    let from_links = |i: usize| {
        let after = if i < b { f.get(i) } else { boundary.force };
        let before = if i > 0 {
            let previous = f.get(i - 1);
            Vec3::new(0.0 - previous.x, 0.0 - previous.y, 0.0 - previous.z)
        } else {
            Vec3::zeros()
        };
        before + after
    };
    out.spin_accel = spin_accel;
    let inertia = Inertia::of::<SPINNING>(model, spin_rate, spin_accel);
    let inv_mass = &model.inv_mass[..descended];
    if model.forces.is_empty() {
        // the interior of the chain in one pass per component: the links'
        // sum, over the mass, plus the frame's term; its two ends (the tip,
        // the boundary node) as the sum above
        if b > 1 {
            interior::<SPINNING>(b, f, pos, vel, inv_mass, &inertia, acc);
        }
        for i in [0, b] {
            let sum = from_links(i);
            let (ix, iy, iz) =
                inertia.per_mass::<SPINNING>(pos.x()[i], pos.y()[i], vel.x()[i], vel.y()[i]);
            acc.set(
                i,
                Vec3::new(
                    inertia.scaled::<SPINNING>(sum.x, inv_mass[i], ix),
                    inertia.scaled::<SPINNING>(sum.y, inv_mass[i], iy),
                    inertia.scaled::<SPINNING>(sum.z, inv_mass[i], iz),
                ),
            );
        }
        return;
    }
    for i in 0..descended {
        acc.set(i, from_links(i));
    }
    let anchor = (!model.is_released(descended)).then_some(boundary.anchor);
    crate::model::forces::add_external_forces(
        &model.forces,
        t,
        descended,
        pos,
        vel,
        &model.share,
        &model.mass,
        anchor,
        acc,
    );
    let (ax, ay, az) = acc.xyz_mut();
    for i in 0..descended {
        let (ix, iy, iz) =
            inertia.per_mass::<SPINNING>(pos.x()[i], pos.y()[i], vel.x()[i], vel.y()[i]);
        ax[i] = inertia.scaled::<SPINNING>(ax[i], inv_mass[i], ix);
        ay[i] = inertia.scaled::<SPINNING>(ay[i], inv_mass[i], iy);
        az[i] = inertia.scaled::<SPINNING>(az[i], inv_mass[i], iz);
    }
}

/// The accelerations of the chain's interior nodes `1..b`, one component
/// per pass: `((0 − f_{i−1}) + f_i)/m_i` from the links' forces `f`, plus
/// the frame's terms when spinning.
#[inline(always)]
fn interior<const SPINNING: bool>(
    b: usize,
    f: &Components,
    pos: &Components,
    vel: &Components,
    inv_mass: &[Real],
    inertia: &Inertia,
    acc: &mut Components,
) {
    let inner = 1..b;
    let (x, y) = (&pos.x()[inner.clone()], &pos.y()[inner.clone()]);
    let (vx, vy) = (&vel.x()[inner.clone()], &vel.y()[inner.clone()]);
    let inv_mass = &inv_mass[inner.clone()];
    let (ax, ay, az) = acc.xyz_mut();
    component::<SPINNING>(&f.x()[..b], inv_mass, &mut ax[inner.clone()], |j| {
        inertia.per_mass::<SPINNING>(x[j], y[j], vx[j], vy[j]).0
    });
    component::<SPINNING>(&f.y()[..b], inv_mass, &mut ay[inner.clone()], |j| {
        inertia.per_mass::<SPINNING>(x[j], y[j], vx[j], vy[j]).1
    });
    component::<SPINNING>(&f.z()[..b], inv_mass, &mut az[inner], |_| 0.0);
}

/// One component of [`interior`] (`out[j]` is node `j + 1`'s): the sum
/// `(0 − f[j]) + f[j + 1]` over the mass, plus `term(j)` when spinning.
#[inline(always)]
fn component<const SPINNING: bool>(
    f: &[Real],
    inv_mass: &[Real],
    out: &mut [Real],
    term: impl Fn(usize) -> Real,
) {
    let m = out.len();
    let (before, after, inv_mass) = (&f[..m], &f[1..=m], &inv_mass[..m]);
    for j in 0..m {
        let sum = (0.0 - before[j]) + after[j];
        out[j] = if SPINNING {
            sum * inv_mass[j] + term(j)
        } else {
            sum * inv_mass[j]
        };
    }
}

/// The rotating-frame terms (14) per unit mass at one time: the same
/// factors on every descended node, each term switched by the scenario (all
/// on for the model); nothing in a fixed frame.
#[derive(Debug, Clone, Copy)]
struct Inertia {
    hub_offset: Real,
    omega2: Real,
    euler_accel: Real,
    coriolis_rate: Real,
}

impl Inertia {
    #[inline(always)]
    fn of<const SPINNING: bool>(model: &Model, spin_rate: Real, spin_accel: Real) -> Inertia {
        match &model.spacecraft {
            Some(sc) if SPINNING => {
                let (centrifugal, coriolis, euler) = sc.terms.factors();
                Inertia {
                    hub_offset: sc.hub_offset,
                    omega2: centrifugal * spin_rate * spin_rate,
                    euler_accel: euler * spin_accel,
                    coriolis_rate: 2.0 * coriolis * spin_rate,
                }
            }
            _ => Inertia {
                hub_offset: 0.0,
                omega2: 0.0,
                euler_accel: 0.0,
                coriolis_rate: 0.0,
            },
        }
    }

    /// The terms at a node at `(x, y, ·)` moving at `(vx, vy, ·)`, with
    /// `ρ = (x + L0, y, z)` the node from the spin axis (z: none).
    #[inline(always)]
    fn per_mass<const SPINNING: bool>(
        &self,
        x: Real,
        y: Real,
        vx: Real,
        vy: Real,
    ) -> (Real, Real, Real) {
        if !SPINNING {
            return (0.0, 0.0, 0.0);
        }
        let (rho_x, rho_y) = (x + self.hub_offset, y);
        (
            self.omega2 * rho_x + self.euler_accel * rho_y + self.coriolis_rate * vy,
            self.omega2 * rho_y - self.euler_accel * rho_x - self.coriolis_rate * vx,
            0.0,
        )
    }

    /// A component of a node's acceleration: its force over its mass, plus
    /// the frame's term when spinning.
    #[inline(always)]
    fn scaled<const SPINNING: bool>(&self, force: Real, inv_mass: Real, term: Real) -> Real {
        if SPINNING {
            force * inv_mass + term
        } else {
            force * inv_mass
        }
    }
}

/// The right-hand side for states stored one vector per node (the implicit
/// methods' layout and the tests'), through component-wise buffers of its own.
#[derive(Debug, Clone)]
pub struct VectorRhs {
    isa: Isa,
    pos: Components,
    vel: Components,
    out: Accelerations,
}

impl VectorRhs {
    /// A workspace for `nodes` nodes.
    pub fn new(nodes: usize) -> VectorRhs {
        VectorRhs {
            isa: Isa::best(),
            pos: Components::zeros(nodes),
            vel: Components::zeros(nodes),
            out: Accelerations::new(nodes),
        }
    }

    /// [`accelerations`] at time `t` of the nodes at `pos`, `vel`, with
    /// the state's other degrees of freedom at `scalars`, into `out`. (Only
    /// the descended nodes and the boundary link's far end are read: the
    /// others' accelerations are the bobbin's.)
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate<const SPINNING: bool>(
        &mut self,
        model: &Model,
        t: Real,
        descended: usize,
        pos: &[Vec3],
        vel: &[Vec3],
        scalars: &Scalars,
        out: &mut Rates,
    ) {
        let read = (descended + 1).min(pos.len());
        self.pos.load(&pos[..read]);
        self.vel.load(&vel[..read]);
        let phase = BobbinPhase::of_scalars(model, t, scalars);
        accelerations::<SPINNING>(
            self.isa,
            model,
            t,
            &phase,
            descended,
            &self.pos,
            &self.vel,
            scalars,
            &mut self.out,
        );
        self.out.acc.store(&mut out.acc);
        out.spin_accel = self.out.spin_accel;
        out.reel_accel = self.out.reel_accel;
    }
}

/// [`accelerations`] of `state` at time `t` [s] with `descended` nodes off the bobbin.
pub fn accelerations_of(
    isa: Isa,
    model: &Model,
    t: Real,
    descended: usize,
    state: &State,
    out: &mut Accelerations,
) {
    let scalars = state.scalars();
    let phase = BobbinPhase::of_scalars(model, t, &scalars);
    let (pos, vel, y) = (&state.pos, &state.vel, &scalars);
    if model.spacecraft.is_some() {
        accelerations::<true>(isa, model, t, &phase, descended, pos, vel, y, out);
    } else {
        accelerations::<false>(isa, model, t, &phase, descended, pos, vel, y, out);
    }
}

/// The link Jacobians of the descended chain with the bobbin at angle and
/// rate `(phi, phi_dot)` [rad, rad/s] and `descended` nodes off it, for an
/// implicit method: `out[i]` for the link from node `i` to `i + 1`
/// (`i < D − 1`, 0-based), `out[D − 1]` for the boundary link, whose far end
/// (`Q`, or a node on the bobbin) moves with the bobbin and so does not
/// depend on the nodes' state (a dynamic reel's own coupling:
/// [`reel_coupling`]); each link's transverse stiffness at its reference
/// `stretch` [m] where given (`stretch[i]` for `out[i]`). Returns the far
/// end of the boundary link [m] (where its reaction acts on the body).
pub fn chain_jacobian(
    model: &Model,
    (phi, phi_dot): (Real, Real),
    descended: usize,
    pos: &[Vec3],
    vel: &[Vec3],
    out: &mut [LinkJacobian],
    stretch: &[Option<Real>],
) -> Vec3 {
    let b = descended - 1;
    for (i, jacobian) in out[..b].iter_mut().enumerate() {
        *jacobian = inner_link_jacobian(model, i, pos, vel, stretch[i]);
    }
    let ends = BoundaryEnds::of(descended, pos, vel);
    let (boundary, anchor) =
        boundary_link_jacobian(model, descended, phi, phi_dot, &ends, stretch[b]);
    out[b] = boundary;
    anchor
}

/// How the boundary link's force on the boundary node, the body's `Ω̇` and
/// a dynamic reel's `φ̈` change with the boundary node's position and
/// velocity and with the reel's angle and rate: the rows and columns that
/// border the chain's iteration matrix with the reel's unknown in the
/// implicit methods (the chain's own block and `∂Ω̇/∂x_b`: [`chain_jacobian`],
/// [`spin_acceleration_row`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReelCoupling {
    /// `∂F/∂φ` [N/rad] of the link's force on the boundary node.
    pub force_wrt_angle: Vec3,
    /// `∂F/∂φ̇` [N·s/rad].
    pub force_wrt_rate: Vec3,
    /// `∂Ω̇/∂φ` [1/s²] (0 without a spacecraft).
    pub spin_wrt_angle: Real,
    /// `∂Ω̇/∂φ̇` [1/s].
    pub spin_wrt_rate: Real,
    /// `∂φ̈/∂x_b` [1/(m·s²)].
    pub reel_wrt_position: Vec3,
    /// `∂φ̈/∂v_b` [1/(m·s)].
    pub reel_wrt_velocity: Vec3,
    /// `∂φ̈/∂φ` [1/s²].
    pub reel_wrt_angle: Real,
    /// `∂φ̈/∂φ̇` [1/s].
    pub reel_wrt_rate: Real,
}

impl ReelCoupling {
    pub const ZERO: ReelCoupling = ReelCoupling {
        force_wrt_angle: Vec3::new(0.0, 0.0, 0.0),
        force_wrt_rate: Vec3::new(0.0, 0.0, 0.0),
        spin_wrt_angle: 0.0,
        spin_wrt_rate: 0.0,
        reel_wrt_position: Vec3::new(0.0, 0.0, 0.0),
        reel_wrt_velocity: Vec3::new(0.0, 0.0, 0.0),
        reel_wrt_angle: 0.0,
        reel_wrt_rate: 0.0,
    };
}

/// [`ReelCoupling`] of a dynamic reel at angle and rate `reel` [rad,
/// rad/s] and time `t` [s] with `descended` nodes off, the boundary link
/// between `ends`, by forward differences of the link's force, the body's
/// `Ω̇` (16) and the reel's `φ̈` ([`reel_acceleration`], its torque
/// expression included): the boundary node moved by `δx = √ε·ℓ` (`ℓ` the
/// link's length, at least the tangent link's `ε`), its velocity by
/// `δx/time_scale`, the reel by `δx/R` and `δx/(R·time_scale)`
/// (`time_scale` [s]: the stage's `hγ`, over which a move `δx` is a
/// velocity `δx/hγ`). The differences are off by terms of order `√ε`,
/// which cost the Newton iteration little (5.5 iterations a stage on
/// spin-deploy-brake at `c = 1e7`, against 5.6 on the prescribed
/// paper-heliogyro at the same stiffness); they cover every torque
/// expression and the spiral without a derivative of their own.
pub fn reel_coupling(
    model: &Model,
    reel: &Reel,
    t: Real,
    descended: usize,
    (phi, phi_dot): (Real, Real),
    ends: &BoundaryEnds,
    time_scale: Real,
) -> ReelCoupling {
    let respond = |(phi, phi_dot): (Real, Real), ends: &BoundaryEnds| {
        let link = boundary_link(model, descended, phi, phi_dot, ends);
        // (the spin control's part is constant here: its dependence on the
        // reel is left out of the iteration matrix, as is its spin angle's)
        let spin = model
            .spacecraft
            .as_ref()
            .map_or(0.0, |sc| spin_acceleration(sc, &link));
        let reel_accel = reel_acceleration(model, reel, t, descended, (phi, phi_dot), ends, &link);
        (link, spin, reel_accel)
    };
    let (link, spin, reel_accel) = respond((phi, phi_dot), ends);
    let root_eps = Real::EPSILON.sqrt();
    let length = (link.anchor - ends.node.0).norm();
    let dx = root_eps * length.max(model.thread.epsilon);
    let dv = dx / time_scale;
    let d_phi = dx / model.winding.radius(phi);
    let d_phi_dot = d_phi / time_scale;
    let mut c = ReelCoupling::ZERO;
    for k in 0..3 {
        let mut moved = *ends;
        moved.node.0[k] += dx;
        c.reel_wrt_position[k] = (respond((phi, phi_dot), &moved).2 - reel_accel) / dx;
        let mut moved = *ends;
        moved.node.1[k] += dv;
        c.reel_wrt_velocity[k] = (respond((phi, phi_dot), &moved).2 - reel_accel) / dv;
    }
    let (by_angle, spin_by_angle, reel_by_angle) = respond((phi + d_phi, phi_dot), ends);
    c.force_wrt_angle = (by_angle.force - link.force) / d_phi;
    c.spin_wrt_angle = (spin_by_angle - spin) / d_phi;
    c.reel_wrt_angle = (reel_by_angle - reel_accel) / d_phi;
    let (by_rate, spin_by_rate, reel_by_rate) = respond((phi, phi_dot + d_phi_dot), ends);
    c.force_wrt_rate = (by_rate.force - link.force) / d_phi_dot;
    c.spin_wrt_rate = (spin_by_rate - spin) / d_phi_dot;
    c.reel_wrt_rate = (reel_by_rate - reel_accel) / d_phi_dot;
    c
}

/// `∂a/∂x` and `∂a/∂v` of the rotating-frame terms (14) per unit mass at spin
/// rate `Ω` [rad/s] and angular acceleration `Ω̇` [rad/s²] (the same on every
/// descended node): centrifugal and Euler by position, Coriolis by velocity.
#[inline(always)]
pub fn inertial_jacobian(sc: &Spacecraft, spin_rate: Real, spin_accel: Real) -> (Mat3, Mat3) {
    let (centrifugal, coriolis, euler) = sc.terms.factors();
    let w2 = centrifugal * spin_rate * spin_rate;
    let (e, c) = (euler * spin_accel, 2.0 * coriolis * spin_rate);
    (
        Mat3::new(w2, e, 0.0, -e, w2, 0.0, 0.0, 0.0, 0.0),
        Mat3::new(0.0, c, 0.0, -c, 0.0, 0.0, 0.0, 0.0, 0.0),
    )
}

/// The derivatives of a descended node's rotating-frame acceleration (14)
/// with respect to the body's `Ω̇` (the Euler term's column `(ρ_y, −ρ_x, 0)`)
/// and `Ω` (centrifugal and Coriolis), at its position `p` [m] and velocity
/// `v` [m/s] and spin rate `Ω` [rad/s].
#[inline(always)]
pub fn inertial_spin_derivatives(
    sc: &Spacecraft,
    p: &Vec3,
    v: &Vec3,
    spin_rate: Real,
) -> (Vec3, Vec3) {
    let (centrifugal, coriolis, euler) = sc.terms.factors();
    let rho = from_spin_axis(sc, p);
    let wrt_spin_accel = Vec3::new(rho.y, -rho.x, 0.0) * euler;
    let wrt_spin_rate = Vec3::new(
        2.0 * (centrifugal * spin_rate * rho.x + coriolis * v.y),
        2.0 * (centrifugal * spin_rate * rho.y - coriolis * v.x),
        0.0,
    );
    (wrt_spin_accel, wrt_spin_rate)
}

/// `∂Ω̇/∂A_b` of [`spin_acceleration`], for the boundary node's stage
/// acceleration `A_b`, given `coupling` `= −∂F/∂A_b` of the boundary link's
/// force and the far end `anchor` [m] where its reaction acts:
/// `Ω̇ = T/J`, `T = N·[ρ_anchor × (−F)]_z`.
#[inline(always)]
pub fn spin_acceleration_row(sc: &Spacecraft, anchor: &Vec3, coupling: &Mat3) -> Vec3 {
    let rho = from_spin_axis(sc, anchor);
    (coupling.row(1).transpose() * rho.x - coupling.row(0).transpose() * rho.y)
        * (sc.blades as Real / sc.inertia)
}
