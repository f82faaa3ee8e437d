//! The right-hand side of the equations of motion (MODEL.md §5, §8): a pure
//! function of `(t, state, groups, model)` writing into a caller's buffer,
//! and beside it the parts of its Jacobian that the implicit methods need.
//! No allocation, no I/O, no logging.

use crate::math::{Mat3, Real, Vec3, cross_z};
use crate::model::links::{
    BoundaryLink, LinkJacobian, boundary_link, boundary_link_jacobian, inner_link_force,
    inner_link_jacobian,
};
use crate::model::state::Rates;
use crate::model::{Model, Spacecraft};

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
    let b = descended - 1;
    for a in &mut acc[..=b] {
        *a = Vec3::zeros();
    }
    for i in 0..b {
        let f = inner_link_force(model, i, pos, vel);
        acc[i] += f;
        acc[i + 1] -= f;
    }
    let boundary = boundary_link(model, descended, k.phi, k.phi_dot, pos, vel);
    acc[b] += boundary.force;
    if !model.forces.is_empty() {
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
/// nodes off the bobbin, for an implicit method: `out[i]` for the link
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
    let b = descended - 1;
    for (i, jacobian) in out[..b].iter_mut().enumerate() {
        *jacobian = inner_link_jacobian(model, i, pos, vel);
    }
    let k = model.bobbin.law.kinematics(t);
    let (boundary, anchor) = boundary_link_jacobian(model, descended, k.phi, k.phi_dot, pos, vel);
    out[b] = boundary;
    anchor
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
