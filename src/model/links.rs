//! The spring-damper links of the thread (MODEL.md §5, (3), (4)), each force
//! with its Jacobian beside it, and the boundary node's link: its far end,
//! velocity and rest length built in one place ([`boundary_geometry`]) for
//! the force, the Jacobian and the implicit methods' update bounds.

use crate::math::{Mat3, Real, Vec3};
use crate::model::state::Components;
use crate::model::{Boundary, Links, Model, Thread};

/// Where a link's direction is undefined: below `length` [m] the unit
/// vector `direction` is used instead.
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
/// and `w = v_b − v_a`,
/// `∂F/∂Δr = c·(e·eᵀ + (1 − l0/ℓ)·P) + (d/ℓ)·((w·e)·P + e·(P·w)ᵀ)` and
/// `∂F/∂Δv = d·e·eᵀ`. Where the direction is fixed (degenerate), `P` is dropped.
/// With a reference `stretch` [m] the transverse `c·(1 − l0/ℓ)` is taken as
/// `c·stretch/ℓ`, the tension of that stretch over the iterate's length (an
/// implicit method's matrix at a tension it trusts more than its guess's:
/// `Dirk::reference_stretch`); either is held at 0 or more (a compressed
/// link is not given a negative stiffness).
#[inline(always)]
fn link_jacobian(
    thread: &Thread,
    rest_length: Real,
    (ra, va): (&Vec3, &Vec3),
    (rb, vb): (&Vec3, &Vec3),
    degenerate: Degenerate,
    stretch: Option<Real>,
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
    let relative_velocity = vb - va;
    let axial = e * e.transpose();
    let transverse = Mat3::identity() - axial;
    let along = relative_velocity.dot(&e);
    let sideways = transverse * relative_velocity;
    LinkJacobian {
        wrt_position: axial * stiffness
            + transverse
                * (stiffness
                    * stretch
                        .map_or(1.0 - rest_length / length, |e| e / length)
                        .max(0.0)
                    + damping * along / length)
            + e * sideways.transpose() * (damping / length),
        wrt_velocity: axial * damping,
    }
}

/// The forces [N] on node `i` of the inner links from `i` to `i + 1`, for
/// `i < links`, into `out`, from positions and velocities stored component
/// by component: the arithmetic of [`link`] element by element, without a
/// branch per link (the slack and the zero-length cases are selections), so
/// that the loop streams and vectorises. `out` past `links` holds junk.
#[inline(always)]
pub fn inner_link_forces(
    model: &Model,
    links: usize,
    pos: &Components,
    vel: &Components,
    out: &mut Components,
) {
    match model.thread.links {
        Links::Linear => inner_link_forces_of::<false>(model, links, pos, vel, out),
        Links::TensionOnly => inner_link_forces_of::<true>(model, links, pos, vel, out),
    }
}

/// [`inner_link_forces`] for linear or tension-only links.
#[inline(always)]
fn inner_link_forces_of<const TENSION_ONLY: bool>(
    model: &Model,
    links: usize,
    pos: &Components,
    vel: &Components,
    out: &mut Components,
) {
    let thread = &model.thread;
    let (stiffness, damping, rest_length) = (thread.stiffness, thread.damping, model.l0);
    // in whole vectors: the links past the last (to the padding, or to the
    // nodes on the bobbin) are computed and not used
    let links = links.div_ceil(Components::LANES) * Components::LANES;
    let nodes = links + 1;
    let ((x, y, z), (vx, vy, vz)) = (pos.padded(), vel.padded());
    let (x, y, z) = (&x[..nodes], &y[..nodes], &z[..nodes]);
    let (vx, vy, vz) = (&vx[..nodes], &vy[..nodes], &vz[..nodes]);
    let (fx, fy, fz) = out.padded_mut();
    let (fx, fy, fz) = (&mut fx[..links], &mut fy[..links], &mut fz[..links]);
    for i in 0..links {
        let (dx, dy, dz) = (x[i + 1] - x[i], y[i + 1] - y[i], z[i + 1] - z[i]);
        let length = (dx * dx + dy * dy + dz * dz).sqrt();
        let inverse = length.recip();
        let degenerate = length < INNER_DEGENERATE.length;
        let (ex, ey, ez) = if degenerate {
            (0.0, 0.0, 0.0)
        } else {
            (dx * inverse, dy * inverse, dz * inverse)
        };
        let along = (vx[i + 1] - vx[i]) * ex + (vy[i + 1] - vy[i]) * ey + (vz[i + 1] - vz[i]) * ez;
        let tension = stiffness * (length - rest_length) + damping * along;
        let slack = TENSION_ONLY && tension < 0.0;
        (fx[i], fy[i], fz[i]) = if slack {
            (0.0, 0.0, 0.0)
        } else {
            (ex * tension, ey * tension, ez * tension)
        };
    }
}

/// The tension [N] of the link from node `i` to `i + 1` (0-based), as the
/// right-hand side computes it (0 when a tension-only link is slack).
pub fn link_tension(model: &Model, i: usize, pos: &Components, vel: &Components) -> Real {
    link(
        &model.thread,
        model.l0,
        (&pos.get(i), &vel.get(i)),
        (&pos.get(i + 1), &vel.get(i + 1)),
        INNER_DEGENERATE,
    )
    .1
}

/// The Jacobian of the inner link from node `i` to `i + 1` (0-based), its
/// transverse stiffness at the reference `stretch` [m] where given.
#[inline(always)]
pub fn inner_link_jacobian(
    model: &Model,
    i: usize,
    pos: &[Vec3],
    vel: &[Vec3],
    stretch: Option<Real>,
) -> LinkJacobian {
    link_jacobian(
        &model.thread,
        model.l0,
        (&pos[i], &vel[i]),
        (&pos[i + 1], &vel[i + 1]),
        INNER_DEGENERATE,
        stretch,
    )
}

/// The boundary node's link to the thread on the bobbin (MODEL.md §5), as
/// geometry: its far end, how that end moves, and its rest length.
#[derive(Debug, Clone, Copy)]
pub struct BoundaryGeometry {
    /// The far end [m]: `Q` for the tangent link, node `D+1` for the chord link.
    pub anchor: Vec3,
    /// The far end's velocity [m/s] (by the bobbin law; not a state of the link).
    pub anchor_velocity: Vec3,
    /// Rest length [m]: `l0(t) = r·(φ − (φ_D)_desc)` (10) (on a spiral the
    /// thread paid out since the boundary node left, `s(φ) − s((φ_D)_desc)`),
    /// or `l0` for the chord.
    pub rest_length: Real,
    degenerate: Degenerate,
}

/// The states the boundary link depends on: the boundary node's position and
/// velocity, and the next node's (on the bobbin: the chord link's far end).
#[derive(Debug, Clone, Copy)]
pub struct BoundaryEnds {
    pub node: (Vec3, Vec3),
    pub next: (Vec3, Vec3),
}

impl BoundaryEnds {
    /// The ends with `descended` nodes off the bobbin, from every node's
    /// position and velocity (the next node is the boundary node itself
    /// once the thread is released).
    #[inline(always)]
    pub fn of(descended: usize, pos: &[Vec3], vel: &[Vec3]) -> BoundaryEnds {
        let b = descended - 1;
        let next = (b + 1).min(pos.len() - 1);
        BoundaryEnds {
            node: (pos[b], vel[b]),
            next: (pos[next], vel[next]),
        }
    }
}

impl BoundaryEnds {
    /// [`BoundaryEnds::of`] from positions and velocities stored component
    /// by component.
    #[inline(always)]
    pub fn of_components(descended: usize, pos: &Components, vel: &Components) -> BoundaryEnds {
        let b = descended - 1;
        let next = (b + 1).min(pos.len() - 1);
        BoundaryEnds {
            node: (pos.get(b), vel.get(b)),
            next: (pos.get(next), vel.get(next)),
        }
    }
}

/// The boundary link's geometry with `descended` nodes (D ≥ 1) at bobbin angle
/// and rate `phi`, `phi_dot`; `None` once the thread is released (no link).
#[inline(always)]
pub fn boundary_geometry(
    model: &Model,
    descended: usize,
    phi: Real,
    phi_dot: Real,
    ends: &BoundaryEnds,
) -> Option<BoundaryGeometry> {
    if model.is_released(descended) {
        return None;
    }
    let b = descended - 1;
    Some(match model.thread.boundary {
        Boundary::Tangent => {
            // Q at the top of the turn unwinding, moving with its radius
            let w = &model.winding;
            let r = w.radius(phi);
            BoundaryGeometry {
                anchor: Vec3::new(0.0, 0.0, r),
                anchor_velocity: Vec3::new(r * phi_dot, 0.0, w.radius_rate(phi_dot)),
                rest_length: w.paid_out_between(model.descent_angle(b), phi),
                degenerate: Degenerate {
                    length: model.thread.epsilon,
                    direction: Vec3::new(-1.0, 0.0, 0.0),
                },
            }
        }
        Boundary::Chord => BoundaryGeometry {
            anchor: ends.next.0,
            anchor_velocity: ends.next.1,
            rest_length: model.l0,
            degenerate: INNER_DEGENERATE,
        },
    })
}

/// The boundary link's force on the boundary node and its reaction on the bobbin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryLink {
    /// Force on the boundary node [N].
    pub force: Vec3,
    /// Axial tension [N], positive when the link pulls.
    pub tension: Real,
    /// Where the reaction `−force` acts on the bobbin [m]: `Q` for the tangent
    /// link, node `D+1` for the chord link (`Q`, with no force, once released).
    pub anchor: Vec3,
    /// Rest length [m]: `l0(t) = r·(φ − (φ_D)_desc)` (10) (on a spiral the
    /// thread paid out since the boundary node left, `s(φ) − s((φ_D)_desc)`),
    /// or `l0` for the chord.
    pub rest_length: Real,
}

/// The boundary node's link at bobbin angle / rate `phi`, `phi_dot` with
/// `descended` nodes (D ≥ 1).
#[inline(always)]
pub fn boundary_link(
    model: &Model,
    descended: usize,
    phi: Real,
    phi_dot: Real,
    ends: &BoundaryEnds,
) -> BoundaryLink {
    let Some(g) = boundary_geometry(model, descended, phi, phi_dot, ends) else {
        return BoundaryLink {
            force: Vec3::zeros(),
            tension: 0.0,
            anchor: model.tangent_point(phi),
            rest_length: 0.0,
        };
    };
    let (force, tension) = link(
        &model.thread,
        g.rest_length,
        (&ends.node.0, &ends.node.1),
        (&g.anchor, &g.anchor_velocity),
        g.degenerate,
    );
    BoundaryLink {
        force,
        tension,
        anchor: g.anchor,
        rest_length: g.rest_length,
    }
}

/// The tangent link's length [m] from the boundary node at `node` to `Q` at
/// `anchor`, and its unit vector from the node to `Q` (`−X` where the two
/// are closer than `ε`, (11)).
#[inline(always)]
pub fn tangent_direction(model: &Model, anchor: &Vec3, node: &Vec3) -> (Real, Vec3) {
    let dr = anchor - node;
    let length = dr.norm();
    if length < model.thread.epsilon {
        (length, Vec3::new(-1.0, 0.0, 0.0))
    } else {
        (length, dr / length)
    }
}

/// The boundary link's generalised force on a dynamic reel's angle `φ`
/// [N·m] at bobbin angle `phi` [rad], the link `link` between `ends` (the
/// tangent link: `Q` on the turn unwinding). It is derived from the link's
/// own energy and dissipation, so that the reel and the thread exchange
/// exactly the work the link does: with `U = c·(ℓ − l0(φ))²/2`,
/// `∂l0/∂φ = R`, `∂ℓ/∂φ = e·∂Q/∂φ = −2·growth·e_z` (`e` from the node to
/// `Q`) the spring gives `T_el·(R + 2·growth·e_z)`; with the damper's
/// `d·ζ²/2`, `ζ = (v_Q − v_D)·e`, `∂v_Q/∂φ̇ = (R, 0, −2·growth)`, it gives
/// `−T_d·(R·e_x − 2·growth·e_z)`. Along the thread's nominal direction
/// (`e = −X`) both are the moment `T·R`. Zero once released, and for a
/// slack tension-only link.
#[inline(always)]
pub fn boundary_reel_torque(
    model: &Model,
    descended: usize,
    phi: Real,
    ends: &BoundaryEnds,
    link: &BoundaryLink,
) -> Real {
    let thread = &model.thread;
    if model.is_released(descended) || (thread.links == Links::TensionOnly && link.tension <= 0.0) {
        return 0.0;
    }
    let w = &model.winding;
    let radius = w.radius(phi);
    let (length, e) = tangent_direction(model, &link.anchor, &ends.node.0);
    let elastic = thread.stiffness * (length - link.rest_length);
    let damping = link.tension - elastic;
    let slope = 2.0 * w.growth;
    radius * (elastic - damping * e.x) + slope * e.z * (elastic + damping)
}

/// The Jacobian of the boundary link's force on the boundary node (its far
/// end moves by the bobbin law, so it is a function of the boundary node
/// alone), and the far end [m] where its reaction acts on the body (`Q`
/// with a zero Jacobian once the thread is released); its transverse
/// stiffness at the reference `stretch` [m] where given.
#[inline(always)]
pub fn boundary_link_jacobian(
    model: &Model,
    descended: usize,
    phi: Real,
    phi_dot: Real,
    ends: &BoundaryEnds,
    stretch: Option<Real>,
) -> (LinkJacobian, Vec3) {
    let Some(g) = boundary_geometry(model, descended, phi, phi_dot, ends) else {
        return (LinkJacobian::ZERO, model.tangent_point(phi));
    };
    let jacobian = link_jacobian(
        &model.thread,
        g.rest_length,
        (&ends.node.0, &ends.node.1),
        (&g.anchor, &g.anchor_velocity),
        g.degenerate,
        stretch,
    );
    (jacobian, g.anchor)
}
