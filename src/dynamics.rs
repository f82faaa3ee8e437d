//! The right-hand side of the equations of motion (MODEL.md §5, §8): a pure
//! function of `(t, state, groups, model)` writing into a caller's buffer.
//! No allocation, no I/O, no logging.

use crate::math::{Mat3, Real, Vec3, cross_z};
use crate::model::{Boundary, Links, Model, Spacecraft, Thread};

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

/// The force on node `a` [N] of the spring-damper link `a → b` (3), (4), and its
/// axial tension [N] (positive when the link pulls `a` towards `b`).
/// Where a link's direction is undefined: below `length` [m] the unit vector
/// `direction` is used instead.
#[derive(Debug, Clone, Copy)]
struct Degenerate {
    length: Real,
    direction: Vec3,
}

/// An inner link is degenerate only at zero length; it then carries no force
/// along an undefined direction.
const INNER_DEGENERATE: Degenerate = Degenerate {
    length: Real::MIN_POSITIVE,
    direction: Vec3::new(0.0, 0.0, 0.0),
};

/// The force on end `a` [N] of the spring-damper link `a → b` (3), (4), and its
/// axial tension [N] (positive when the link pulls `a` towards `b`). Each end is
/// `(position, velocity)`.
#[inline(always)]
fn link(
    thread: &Thread,
    rest_length: Real,
    (ra, va): (&Vec3, &Vec3),
    (rb, vb): (&Vec3, &Vec3),
    degenerate: Degenerate,
) -> (Vec3, Real) {
    let (stiffness, damping) = (thread.stiffness, thread.damping);
    let dr = rb - ra;
    let length = dr.norm();
    // one division per link: the reciprocal, then three products
    let direction = if length < degenerate.length {
        degenerate.direction
    } else {
        dr * length.recip()
    };
    let tension = stiffness * (length - rest_length) + damping * (vb - va).dot(&direction);
    if thread.links == Links::TensionOnly && tension < 0.0 {
        return (Vec3::zeros(), 0.0);
    }
    (direction * tension, tension)
}

/// The tension [N] of the link from node `i` to `i + 1` (0-based), as the
/// right-hand side computes it (0 when a tension-only link is slack).
pub fn link_tension(model: &Model, i: usize, pos: &[Vec3], vel: &[Vec3]) -> Real {
    link(
        &model.thread,
        model.l0,
        (&pos[i], &vel[i]),
        (&pos[i + 1], &vel[i + 1]),
        INNER_DEGENERATE,
    )
    .1
}

/// The derivatives of a link's force on end `a` (see [`link`]) with respect to
/// the relative position `r_b − r_a` and velocity `v_b − v_a`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkJacobian {
    /// `∂F_a/∂(r_b − r_a)` [N/m].
    pub wrt_position: Mat3,
    /// `∂F_a/∂(v_b − v_a)` [N·s/m].
    pub wrt_velocity: Mat3,
}

impl LinkJacobian {
    pub const ZERO: LinkJacobian = LinkJacobian {
        wrt_position: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        wrt_velocity: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };
}

/// The Jacobian of [`link`]: with `e` the direction, `ℓ` the length, `P = I − e·eᵀ`
/// and `Δv = v_b − v_a`,
/// `∂F/∂Δr = c·(e·eᵀ + (1 − l0/ℓ)·P) + (d/ℓ)·((Δv·e)·P + e·(P·Δv)ᵀ)` and
/// `∂F/∂Δv = d·e·eᵀ`. Where the direction is fixed (degenerate), `P` is dropped.
#[inline(always)]
fn link_jacobian(
    thread: &Thread,
    rest_length: Real,
    (ra, va): (&Vec3, &Vec3),
    (rb, vb): (&Vec3, &Vec3),
    degenerate: Degenerate,
) -> LinkJacobian {
    let (stiffness, damping) = (thread.stiffness, thread.damping);
    let dr = rb - ra;
    let length = dr.norm();
    if thread.links == Links::TensionOnly {
        let (_, tension) = link(thread, rest_length, (ra, va), (rb, vb), degenerate);
        if tension == 0.0 {
            return LinkJacobian::ZERO;
        }
    }
    if length < degenerate.length {
        let e = degenerate.direction;
        let axial = e * e.transpose();
        return LinkJacobian {
            wrt_position: axial * stiffness,
            wrt_velocity: axial * damping,
        };
    }
    let e = dr * length.recip();
    let dv = vb - va;
    let axial = e * e.transpose();
    let transverse = Mat3::identity() - axial;
    let along = dv.dot(&e);
    let dv_transverse = transverse * dv;
    LinkJacobian {
        wrt_position: axial * stiffness
            + transverse
                * (stiffness * (1.0 - rest_length / length).max(0.0) + damping * along / length)
            + e * dv_transverse.transpose() * (damping / length),
        wrt_velocity: axial * damping,
    }
}

/// The boundary node's link to the thread on the bobbin (MODEL.md §5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryLink {
    /// Force on the boundary node [N].
    pub force: Vec3,
    /// Axial tension [N], positive when the link pulls.
    pub tension: Real,
    /// Where the reaction `−force` acts on the bobbin [m]: `Q` for the tangent
    /// link, node `D+1` for the chord link (`Q`, with no force, once released).
    pub anchor: Vec3,
    /// Rest length [m]: `l0(t) = r·(φ − (φ_D)_desc)` (10), or `l0` for the chord.
    pub rest_length: Real,
}

/// The boundary node's link at time `t` with `descended` nodes (D ≥ 1) and bobbin
/// angle / rate `phi`, `phi_dot`.
#[inline(always)]
pub fn boundary_link(
    model: &Model,
    descended: usize,
    phi: Real,
    phi_dot: Real,
    pos: &[Vec3],
    vel: &[Vec3],
) -> BoundaryLink {
    let b = descended - 1;
    let th = &model.thread;
    if model.is_released(descended) {
        return BoundaryLink {
            force: Vec3::zeros(),
            tension: 0.0,
            anchor: model.tangent_point(),
            rest_length: 0.0,
        };
    }
    match th.boundary {
        Boundary::Tangent => {
            let r = model.bobbin.radius;
            let anchor = Vec3::new(0.0, 0.0, r);
            let anchor_velocity = Vec3::new(r * phi_dot, 0.0, 0.0);
            let rest_length = r * (phi - model.descent_angle(b));
            let (force, tension) = link(
                th,
                rest_length,
                (&pos[b], &vel[b]),
                (&anchor, &anchor_velocity),
                Degenerate {
                    length: th.epsilon,
                    direction: Vec3::new(-1.0, 0.0, 0.0),
                },
            );
            BoundaryLink {
                force,
                tension,
                anchor,
                rest_length,
            }
        }
        Boundary::Chord => {
            let (force, tension) = link(
                th,
                model.l0,
                (&pos[b], &vel[b]),
                (&pos[b + 1], &vel[b + 1]),
                INNER_DEGENERATE,
            );
            BoundaryLink {
                force,
                tension,
                anchor: pos[b + 1],
                rest_length: model.l0,
            }
        }
    }
}

/// Position [m] of a point relative to the spin axis, `ρ = (x + L0, y, z)`.
#[inline(always)]
pub fn from_spin_axis(sc: &Spacecraft, p: &Vec3) -> Vec3 {
    Vec3::new(p.x + sc.hub_offset, p.y, p.z)
}

/// Body angular acceleration `Ω̇ = M/J_KA` (15), (16) from the boundary link.
#[inline(always)]
pub fn spin_acceleration(sc: &Spacecraft, link: &BoundaryLink) -> Real {
    let torque = sc.blades as Real * cross_z(&from_spin_axis(sc, &link.anchor), &(-link.force));
    torque / sc.inertia
}

/// Writes the accelerations of every node and of the body at time `t`, with the
/// groups frozen at `descended` nodes off the bobbin (MODEL.md §4).
///
/// `SPINNING` selects the rotating body frame of §8 (inertial forces (14) and the
/// body equation (16)); it must be `model.spacecraft.is_some()`. As a const
/// parameter it removes the spacecraft terms from the fixed-frame loop entirely.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // each loop reads several per-node arrays by index
pub fn accelerations<const SPINNING: bool>(
    model: &Model,
    t: Real,
    descended: usize,
    pos: &[Vec3],
    vel: &[Vec3],
    spin_rate: Real,
    out: &mut Rates,
) {
    let n = model.nodes();
    let k = model.bobbin.law.kinematics(t);
    let r = model.bobbin.radius;
    let acc = &mut out.acc[..n];
    let (pos, vel) = (&pos[..n], &vel[..n]);

    // On the bobbin (2): θ_i = φ − (i−1)·Δφ, by the angle-difference identity so
    // that only one sin/cos is evaluated per call.
    let (s_phi, c_phi) = k.phi.sin_cos();
    let centripetal = k.phi_dot * k.phi_dot;
    for i in descended..n {
        let (cd, sd) = (model.descent_cos[i], model.descent_sin[i]);
        let cos_theta = c_phi * cd + s_phi * sd;
        let sin_theta = s_phi * cd - c_phi * sd;
        acc[i] = Vec3::new(
            r * (k.phi_ddot * cos_theta - centripetal * sin_theta),
            0.0,
            r * (-k.phi_ddot * sin_theta - centripetal * cos_theta),
        );
    }

    // Links between descended nodes (3), (4): each computed once, applied to both ends.
    let th = &model.thread;
    let b = descended - 1;
    for a in &mut acc[..=b] {
        *a = Vec3::zeros();
    }
    for i in 0..b {
        let (f, _) = link(
            th,
            model.l0,
            (&pos[i], &vel[i]),
            (&pos[i + 1], &vel[i + 1]),
            INNER_DEGENERATE,
        );
        acc[i] += f;
        acc[i + 1] -= f;
    }
    let boundary = boundary_link(model, descended, k.phi, k.phi_dot, pos, vel);
    acc[b] += boundary.force;
    if !model.forces.is_empty() {
        let anchor = (!model.is_released(descended)).then_some(boundary.anchor);
        crate::scene::add_external_forces(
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
    }

    if SPINNING {
        let sc = model
            .spacecraft
            .as_ref()
            .expect("SPINNING requires a spacecraft");
        let spin_accel = spin_acceleration(sc, &boundary);
        out.spin_accel = spin_accel;
        // Inertial forces (14) per unit mass on every descended node, each
        // term switched by the scenario (all on for the model).
        let (centrifugal, coriolis, euler) = sc.terms.factors();
        let omega2 = centrifugal * spin_rate * spin_rate;
        let (euler_accel, coriolis_rate) = (euler * spin_accel, 2.0 * coriolis * spin_rate);
        for i in 0..=b {
            let rho = from_spin_axis(sc, &pos[i]);
            let v = &vel[i];
            let inertial = Vec3::new(
                omega2 * rho.x + euler_accel * rho.y + coriolis_rate * v.y,
                omega2 * rho.y - euler_accel * rho.x - coriolis_rate * v.x,
                0.0,
            );
            acc[i] = acc[i] * model.inv_mass[i] + inertial;
        }
    } else {
        out.spin_accel = 0.0;
        for i in 0..=b {
            acc[i] *= model.inv_mass[i];
        }
    }
}

/// The link Jacobians of the descended chain at time `t` with `descended`
/// nodes off the bobbin, for an implicit integrator: `out[i]` for the link
/// from node `i` to `i + 1` (`i < D − 1`, 0-based), `out[D − 1]` for the
/// boundary link, whose far end (`Q`, or a node on the bobbin) moves by the
/// bobbin law and so does not depend on the state. Returns the far end of the
/// boundary link [m] (where its reaction acts on the body).
pub fn chain_jacobian(
    model: &Model,
    t: Real,
    descended: usize,
    pos: &[Vec3],
    vel: &[Vec3],
    out: &mut [LinkJacobian],
) -> Vec3 {
    let th = &model.thread;
    let b = descended - 1;
    for i in 0..b {
        out[i] = link_jacobian(
            th,
            model.l0,
            (&pos[i], &vel[i]),
            (&pos[i + 1], &vel[i + 1]),
            INNER_DEGENERATE,
        );
    }
    let k = model.bobbin.law.kinematics(t);
    if model.is_released(descended) {
        out[b] = LinkJacobian::ZERO;
        return model.tangent_point();
    }
    match th.boundary {
        Boundary::Tangent => {
            let r = model.bobbin.radius;
            let anchor = Vec3::new(0.0, 0.0, r);
            let anchor_velocity = Vec3::new(r * k.phi_dot, 0.0, 0.0);
            out[b] = link_jacobian(
                th,
                r * (k.phi - model.descent_angle(b)),
                (&pos[b], &vel[b]),
                (&anchor, &anchor_velocity),
                Degenerate {
                    length: th.epsilon,
                    direction: Vec3::new(-1.0, 0.0, 0.0),
                },
            );
            anchor
        }
        Boundary::Chord => {
            out[b] = link_jacobian(
                th,
                model.l0,
                (&pos[b], &vel[b]),
                (&pos[b + 1], &vel[b + 1]),
                INNER_DEGENERATE,
            );
            pos[b + 1]
        }
    }
}
