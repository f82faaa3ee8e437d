//! The energy account (`run.energy_account`): the system's energy in the
//! inertial frame, and the power of what is booked as work — the bobbin's
//! drive (or a dynamic reel's torque), the links' damping and the forces
//! without a potential — so that `E(t) − E(0) − W(t) − Σ jumps` is the
//! integration error alone.
//!
//! The system is the body (with a spacecraft: `J·Ω²/2`), the descended
//! nodes of every blade (their inertial kinetic energy, the links' elastic
//! energy, gravity's potential in a fixed frame) and a dynamic reel with
//! the thread wound on it (`(I + I_w)·φ̇²/2` per blade). Under a prescribed
//! law the reel and the nodes on it are moved by the law: what the drive
//! puts in through the boundary link is `−Q·φ̇` per blade, `Q` the link's
//! generalised force on `φ` (the same as a dynamic reel feels); a dynamic
//! reel is driven by its torque, `τ·φ̇`. The damping dissipates `d·ζ²` per
//! link (`ζ` the rate of stretch), and a force without a potential (drag,
//! sunlight, an expression, a uniform load, gravity on a spinning body)
//! works at `F·u` on each node (`u` its inertial velocity).

use crate::math::{Real, Vec3};
use crate::model::dynamics::inertial_velocity;
use crate::model::forces::{Force, add_external_forces};
use crate::model::links::{
    BoundaryEnds, boundary_geometry, boundary_link, boundary_reel_torque, tangent_direction,
};
use crate::model::state::{Components, Scalars, State};
use crate::model::{Links, Model};

/// The work booked by the energy account [J] (as a state, integrated by
/// the method with the motion), or its power [W].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Work {
    /// Of the bobbin's drive (prescribed law) or a dynamic reel's torque.
    pub drive: Real,
    /// Of the links' damping (≤ 0).
    pub damping: Real,
    /// Of the forces without a potential.
    pub forces: Real,
}

impl Work {
    /// The sum of the three.
    pub fn total(&self) -> Real {
        self.drive + self.damping + self.forces
    }

    /// `self + weight·power`, term by term.
    #[inline]
    pub fn add(&self, weight: Real, power: &Work) -> Work {
        Work {
            drive: self.drive + weight * power.drive,
            damping: self.damping + weight * power.damping,
            forces: self.forces + weight * power.forces,
        }
    }
}

/// Whether `force` has a potential the energy counts (gravity in a fixed
/// frame); the others are booked by their work.
fn has_potential(model: &Model, force: &Force) -> bool {
    matches!(force, Force::Gravity { .. }) && model.spacecraft.is_none()
}

/// The blades the thread stands for: 1, or the spacecraft's count.
fn blades(model: &Model) -> Real {
    model
        .spacecraft
        .as_ref()
        .map_or(1.0, |sc| sc.blades as Real)
}

/// A node's inertial velocity [m/s] at `p` moving at `v` in the body frame
/// spinning at `spin_rate` [rad/s] (`v` without a spacecraft).
#[inline]
fn inertial(model: &Model, p: &Vec3, v: &Vec3, spin_rate: Real) -> Vec3 {
    match &model.spacecraft {
        Some(sc) => inertial_velocity(sc, p, v, spin_rate),
        None => *v,
    }
}

/// A link's elastic energy [J] at `length` [m] over `rest` [m] (a slack
/// tension-only link holds none).
#[inline]
fn elastic(model: &Model, length: Real, rest: Real) -> Real {
    let stretch = length - rest;
    if model.thread.links == Links::TensionOnly && stretch < 0.0 {
        return 0.0;
    }
    0.5 * model.thread.stiffness * stretch * stretch
}

/// A link's dissipation [W] at `length − rest` = `stretch` [m] and rate of
/// stretch `zeta` [m/s] (none where a tension-only link is slack).
#[inline]
fn dissipation(model: &Model, stretch: Real, zeta: Real) -> Real {
    let (c, d) = (model.thread.stiffness, model.thread.damping);
    if model.thread.links == Links::TensionOnly && c * stretch + d * zeta < 0.0 {
        return 0.0;
    }
    d * zeta * zeta
}

/// The system's energy [J], in its three kinds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Energy {
    /// Of the body, the descended nodes (inertial) and a dynamic reel.
    pub kinetic: Real,
    /// Of the links.
    pub elastic: Real,
    /// Of the forces that have one (gravity in a fixed frame).
    pub potential: Real,
}

impl Energy {
    /// The sum of the three [J].
    pub fn total(&self) -> Real {
        self.kinetic + self.elastic + self.potential
    }
}

/// The energy [J] of `state` with `descended` nodes off the bobbin at
/// bobbin angle and rate `(phi, phi_dot)`.
pub fn energy(
    model: &Model,
    state: &State,
    descended: usize,
    (phi, phi_dot): (Real, Real),
) -> Energy {
    let (pos, vel) = (&state.pos, &state.vel);
    let mut blade = Energy::default();
    for i in 0..descended {
        let (p, v) = (pos.get(i), vel.get(i));
        blade.kinetic +=
            0.5 * model.mass[i] * inertial(model, &p, &v, state.spin_rate).norm_squared();
        if i + 1 < descended {
            blade.elastic += elastic(model, (pos.get(i + 1) - p).norm(), model.l0);
        }
        for force in model.forces.iter().filter(|f| has_potential(model, f)) {
            if let Force::Gravity { acceleration } = force {
                blade.potential -= model.mass[i] * acceleration.dot(&p);
            }
        }
    }
    let ends = BoundaryEnds::of_components(descended, pos, vel);
    if let Some(g) = boundary_geometry(model, descended, phi, phi_dot, &ends) {
        blade.elastic += elastic(model, (g.anchor - ends.node.0).norm(), g.rest_length);
    }
    if let Some(reel) = model.bobbin.law.reel() {
        blade.kinetic += 0.5 * (reel.inertia + model.wound_inertia[descended]) * phi_dot * phi_dot;
    }
    let body = model.spacecraft.as_ref().map_or(0.0, |sc| {
        0.5 * sc.inertia * state.spin_rate * state.spin_rate
    });
    let n = blades(model);
    Energy {
        kinetic: body + n * blade.kinetic,
        elastic: n * blade.elastic,
        potential: n * blade.potential,
    }
}

/// The power [W] of the booked work at time `t` [s] of the nodes at `pos`,
/// `vel` with `descended` off, the bobbin at `(phi, phi_dot)`, the state's
/// other degrees of freedom at `scalars`; `scratch` holds the forces (its
/// contents are overwritten).
#[allow(clippy::too_many_arguments)]
pub fn power(
    model: &Model,
    t: Real,
    (phi, phi_dot): (Real, Real),
    descended: usize,
    pos: &Components,
    vel: &Components,
    scalars: &Scalars,
    scratch: &mut Components,
) -> Work {
    let spin_rate = scalars.spin_rate();
    let thread = &model.thread;
    let mut damping = 0.0;
    if thread.damping > 0.0 {
        for i in 0..descended.saturating_sub(1) {
            let dr = pos.get(i + 1) - pos.get(i);
            let length = dr.norm();
            if length > 0.0 {
                let zeta = (vel.get(i + 1) - vel.get(i)).dot(&dr) / length;
                damping -= dissipation(model, length - model.l0, zeta);
            }
        }
    }
    let ends = BoundaryEnds::of_components(descended, pos, vel);
    let link = boundary_link(model, descended, phi, phi_dot, &ends);
    if thread.damping > 0.0
        && let Some(g) = boundary_geometry(model, descended, phi, phi_dot, &ends)
    {
        let (length, e) = tangent_direction(model, &g.anchor, &ends.node.0);
        let zeta = (g.anchor_velocity - ends.node.1).dot(&e);
        damping -= dissipation(model, length - g.rest_length, zeta);
    }
    let drive = match model.bobbin.law.reel() {
        Some(reel) => reel.torque.eval(&[t, phi, phi_dot, link.tension]) * phi_dot,
        None => -boundary_reel_torque(model, descended, phi, &ends, &link) * phi_dot,
    };
    let mut forces = 0.0;
    if model.forces.iter().any(|f| !has_potential(model, f)) {
        for i in 0..descended {
            scratch.set(i, Vec3::zeros());
        }
        let anchor = (!model.is_released(descended)).then_some(link.anchor);
        for force in model.forces.iter().filter(|f| !has_potential(model, f)) {
            add_external_forces(
                std::slice::from_ref(force),
                t,
                descended,
                pos,
                vel,
                &model.share,
                &model.mass,
                anchor,
                scratch,
            );
        }
        for i in 0..descended {
            let u = inertial(model, &pos.get(i), &vel.get(i), spin_rate);
            forces += scratch.get(i).dot(&u);
        }
    }
    let n = blades(model);
    Work {
        drive: n * drive,
        damping: n * damping,
        forces: n * forces,
    }
}

/// The energy account at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyAccount {
    /// `E(0)` [J] (less the work the state started with).
    pub initial: Real,
    /// `E(0)` by kind [J].
    pub initial_parts: Energy,
    /// `E(t)` by kind [J].
    pub current_parts: Energy,
    /// The work booked since the start [J].
    pub work: Work,
    /// The sum of the jumps of `E` at descent events [J] (the node joining
    /// the thread, the velocity turn, the links regrouped).
    pub event_jumps: Real,
}

impl EnergyAccount {
    /// `E(t) − E(0) − W − Σ jumps` [J]: the integration error alone (and a
    /// method's numerical dissipation).
    pub fn drift(&self) -> Real {
        self.current() - self.initial - self.work.total() - self.event_jumps
    }

    /// `E(t)` [J].
    pub fn current(&self) -> Real {
        self.current_parts.total()
    }

    /// The size of the account [J], the sum of the magnitudes of its terms,
    /// the energy by kind (so that potential energy turned kinetic counts):
    /// `Σ_kind (|E_k(0)| + |E_k − E_k(0)|) + |W_drive| + |W_damping| +
    /// |W_forces| + |Σ jumps|`.
    pub fn size(&self) -> Real {
        let w = &self.work;
        let (e0, e) = (&self.initial_parts, &self.current_parts);
        let kind = |initial: Real, current: Real| initial.abs() + (current - initial).abs();
        kind(e0.kinetic, e.kinetic)
            + kind(e0.elastic, e.elastic)
            + kind(e0.potential, e.potential)
            + w.drive.abs()
            + w.damping.abs()
            + w.forces.abs()
            + self.event_jumps.abs()
    }
}
