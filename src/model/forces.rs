//! The distributed external forces on the descended thread (MODEL.md §5:
//! `F_ext,i`, the resultant over the node's length of thread) that a scene
//! adds to the bare model.
//!
//! The force terms are a short list composed once per run; the right-hand
//! side walks the list once per call, each term a tight loop over the nodes,
//! so a scene without a term pays nothing for it. Each term states its
//! contribution to the implicit methods' Jacobian beside its force
//! ([`Force::jacobian`]).

use crate::math::{Real, Vec3, stable_norm};
use crate::model::Model;
use crate::model::expression::Expression;
use crate::model::state::Components;
use crate::names::named_enum;

/// The variables an expression of a force may use, in this order.
pub const FORCE_INPUTS: [&str; 7] = ["x", "y", "z", "vx", "vy", "vz", "t"];

/// The solar radiation pressure at 1 AU [N/m²]: the solar constant
/// 1361 W/m² over the speed of light (McInnes, *Solar Sailing*, 1999, §2.3.2).
pub const SOLAR_PRESSURE_1AU: Real = 1361.0 / 299_792_458.0;

named_enum! {
    /// The kinds of [`Force`], by their scenario names (`forces[].kind`).
    pub enum ForceKind {
        Uniform = "uniform",
        Gravity = "gravity",
        SolarPressure = "solar_pressure",
        LinearDrag = "linear_drag",
        Expression = "expression",
    }
}

/// One distributed force term on the descended nodes (MODEL.md §5: the
/// resultant over the node's length of thread, `l0`, or `l0/2` at the tip
/// and at a released root; per mass for inertial fields).
#[derive(Debug, Clone, PartialEq)]
pub enum Force {
    /// A constant force per length [N/m].
    Uniform { per_length: Vec3 },
    /// A uniform field [m/s²]: `m_i·g` on every descended node (tip mass included).
    Gravity { acceleration: Vec3 },
    /// Sunlight on a flat blade of `width` [m] (see [`solar_pressure_per_area`]),
    /// its width along the bobbin axis Y made perpendicular to the local tangent.
    SolarPressure {
        width: Real,
        reflectivity: Real,
        /// Unit vector towards the sun in the bobbin (body) frame.
        sun: Vec3,
        /// Radiation pressure [N/m²].
        pressure: Real,
    },
    /// A resisting medium at rest in the frame: `−k·v` per length,
    /// `coefficient` `k` [N·s/m²].
    LinearDrag { coefficient: Real },
    /// `(fx, fy, fz)` [N/m] of `x, y, z, vx, vy, vz, t` and the constants.
    Expression(Box<[Component; 3]>),
}

impl Force {
    /// Which kind of term this is.
    pub fn kind(&self) -> ForceKind {
        match self {
            Force::Uniform { .. } => ForceKind::Uniform,
            Force::Gravity { .. } => ForceKind::Gravity,
            Force::SolarPressure { .. } => ForceKind::SolarPressure,
            Force::LinearDrag { .. } => ForceKind::LinearDrag,
            Force::Expression(_) => ForceKind::Expression,
        }
    }

    /// This term's share of the Jacobian of the node forces, for the
    /// implicit methods' Newton matrix. Every kind answers: a new kind does
    /// not compile until it says what it contributes.
    pub fn jacobian(&self) -> ForceJacobian {
        match self {
            Force::Uniform { .. } | Force::Gravity { .. } => ForceJacobian::Zero,
            Force::LinearDrag { coefficient } => ForceJacobian::Damping {
                per_length: *coefficient,
            },
            Force::SolarPressure { .. } => ForceJacobian::Omitted {
                why: "sunlight depends on the positions through the local tangent; its \
                      derivative, O(p*w) per radian of turn, is negligible against the links'",
            },
            Force::Expression(f) => {
                if f.iter().all(|c| matches!(c, Component::Constant(_))) {
                    ForceJacobian::Zero
                } else {
                    ForceJacobian::Omitted {
                        why: "an expression of the state is not differentiated for the \
                              Newton matrix",
                    }
                }
            }
        }
    }
}

/// A force term's share of the Jacobian of the node forces. Where a share
/// is [`Omitted`](ForceJacobian::Omitted), Newton's iteration still
/// converges to the exact stage solution (its residual holds the whole
/// force), at most in more iterations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ForceJacobian {
    /// The force does not depend on the state.
    Zero,
    /// An isotropic resistance `k` per length of thread [N·s/m²] on each
    /// node's own velocity: `∂F_i/∂v_i = −k·share_i·I`.
    Damping { per_length: Real },
    /// The force depends on the state, and its derivative is left out of the
    /// Newton matrix, for the reason given.
    Omitted { why: &'static str },
}

impl Force {
    /// A bound [N] of this term's resultant over the whole thread (length
    /// `L`, mass `total_mass` with the tip, paid out at `speed` m/s at most),
    /// for the scene's force scale: its largest magnitude at any state for
    /// the fields, at normal incidence for sunlight, at the pay-out speed for
    /// a drag, and the larger at [`states_a_run_passes`] for an expression.
    pub fn bound(&self, model: &Model, end_time: Option<Real>) -> Real {
        let length = model.thread.length;
        match self {
            Force::Uniform { per_length } => stable_norm(per_length) * length,
            Force::Gravity { acceleration } => stable_norm(acceleration) * model.total_mass(),
            Force::SolarPressure {
                width,
                reflectivity,
                pressure,
                ..
            } => pressure * width * length * (1.0 + reflectivity),
            Force::LinearDrag { coefficient } => {
                coefficient * model.winding.outer_radius * model.bobbin.law.max_rate() * length
            }
            Force::Expression(f) => {
                states_a_run_passes(model, end_time)
                    .iter()
                    .map(|(_, inputs)| {
                        stable_norm(&Vec3::new(
                            f[0].eval(inputs),
                            f[1].eval(inputs),
                            f[2].eval(inputs),
                        ))
                    })
                    .fold(0.0, Real::max)
                    * length
            }
        }
    }
}

/// One component of an expression force: folded to its value at load when it
/// names no input (a constant costs no evaluation in the loop).
#[derive(Debug, Clone, PartialEq)]
pub enum Component {
    Constant(Real),
    Varying(Box<Expression>),
}

impl Component {
    /// The component of `expression`.
    pub fn of(expression: Expression) -> Component {
        if expression.names_no_input() {
            Component::Constant(expression.eval(&[]))
        } else {
            Component::Varying(Box::new(expression))
        }
    }

    #[inline]
    fn eval(&self, inputs: &[Real]) -> Real {
        match self {
            Component::Constant(v) => *v,
            Component::Varying(e) => e.eval(inputs),
        }
    }
}

/// The force per area [N/m²] of sunlight on a flat plate with unit normal
/// `normal`, towards-the-sun unit vector `sun`, pressure `p` and specular
/// reflectivity `ρ` (the rest absorbed): with `cos θ = |n·s|` and `n'` the
/// normal on the side away from the sun,
/// `f = p·cos θ·[(1 − ρ)·(−s) + 2ρ·cos θ·n']`
/// (McInnes, *Solar Sailing*, 1999, eqs. 2.21–2.23, without diffuse
/// reflection or emission). For `ρ = 1` it is along the normal,
/// `2p·cos²θ·n'`; facing the sun, `p·(1 + ρ)` away from it.
#[inline]
pub fn solar_pressure_per_area(
    normal: &Vec3,
    sun: &Vec3,
    pressure: Real,
    reflectivity: Real,
) -> Vec3 {
    let along = normal.dot(sun);
    let cos_theta = along.abs();
    let away = if along > 0.0 { -normal } else { *normal };
    (-sun * (1.0 - reflectivity) + away * (2.0 * reflectivity * cos_theta)) * (pressure * cos_theta)
}

/// Adds the external forces [N] of `forces` at time `t` to `out` for the
/// descended nodes `0..descended` (positions and velocities component by
/// component). `share[i]` is node `i`'s length of thread [m], `mass[i]` its
/// mass; `anchor` is the far end of the boundary link (for the local tangent
/// of the boundary node), `None` when the thread is released.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)] // several per-node arrays by index
#[inline]
pub fn add_external_forces(
    forces: &[Force],
    t: Real,
    descended: usize,
    pos: &Components,
    vel: &Components,
    share: &[Real],
    mass: &[Real],
    anchor: Option<Vec3>,
    out: &mut Components,
) {
    for force in forces {
        match force {
            Force::Uniform { per_length } => {
                for i in 0..descended {
                    out.add(i, per_length * share[i]);
                }
            }
            Force::Gravity { acceleration } => {
                for i in 0..descended {
                    out.add(i, acceleration * mass[i]);
                }
            }
            Force::LinearDrag { coefficient } => {
                for i in 0..descended {
                    let f = vel.get(i) * (coefficient * share[i]);
                    out.add(i, -f);
                }
            }
            Force::SolarPressure {
                width,
                reflectivity,
                sun,
                pressure,
            } => {
                for i in 0..descended {
                    // The blade leaves the bobbin with its width along the
                    // bobbin axis Y and is taken untwisted: its width is Y
                    // made perpendicular to the local tangent, its normal the
                    // tangent × that width.
                    let behind = pos.get(i.saturating_sub(1));
                    let ahead = if i + 1 < descended {
                        pos.get(i + 1)
                    } else {
                        anchor.unwrap_or(pos.get(i))
                    };
                    let Some(tangent) = (behind - ahead).try_normalize(0.0) else {
                        continue;
                    };
                    let across = Vec3::y() - tangent * tangent.y;
                    if let Some(normal) = tangent.cross(&across).try_normalize(1e-12) {
                        let f = solar_pressure_per_area(&normal, sun, *pressure, *reflectivity);
                        out.add(i, f * (width * share[i]));
                    }
                }
            }
            Force::Expression(f) => {
                for i in 0..descended {
                    let (p, v) = (pos.get(i), vel.get(i));
                    let inputs = [p.x, p.y, p.z, v.x, v.y, v.z, t];
                    out.add(
                        i,
                        Vec3::new(f[0].eval(&inputs), f[1].eval(&inputs), f[2].eval(&inputs))
                            * share[i],
                    );
                }
            }
        }
    }
}

/// Two states of the tip a run passes through, as the inputs of an
/// expression (`x, y, z, vx, vy, vz, t`): at `Q` at t = 0, and on the
/// free-unwinding line at half the run (ending at `end_time`, or at the full
/// deployment).
pub fn states_a_run_passes(
    model: &Model,
    end_time: Option<Real>,
) -> [(&'static str, [Real; 7]); 2] {
    let w = &model.winding;
    let r = w.outer_radius;
    let start = model.bobbin.law.kinematics(0.0);
    let half = 0.5 * end_time.or(model.full_deployment_time()).unwrap_or(1.0);
    let k = model.bobbin.law.kinematics(half);
    [
        (
            "the tip at Q at t = 0",
            [0.0, 0.0, r, r * start.phi_dot, 0.0, 0.0, 0.0],
        ),
        (
            "the tip of the free-unwinding line at half the run",
            [
                model.paid_out(k.phi),
                0.0,
                r,
                w.radius(k.phi) * k.phi_dot,
                0.0,
                0.0,
                half,
            ],
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Mat3;

    /// `∂F_i/∂x_j` and `∂F_i/∂v_j` of one term by central differences, at a
    /// bent three-node chain (node 1 the boundary node, anchored at `Q`).
    fn differentiated(force: &Force) -> [[[Mat3; 3]; 2]; 3] {
        let pos = [
            Vec3::new(0.3, 0.05, 0.02),
            Vec3::new(0.2, 0.01, 0.015),
            Vec3::new(0.1, 0.0, 0.01),
        ];
        let vel = [
            Vec3::new(0.1, 0.2, -0.1),
            Vec3::new(0.05, 0.1, 0.0),
            Vec3::new(0.03, 0.0, 0.01),
        ];
        let (share, mass) = ([0.05, 0.1, 0.1], [1e-3, 2e-3, 2e-3]);
        let anchor = Some(Vec3::new(0.0, 0.0, 0.01));
        let forces = std::slice::from_ref(force);
        let total = |pos: &[Vec3], vel: &[Vec3]| {
            let (mut p, mut v, mut out) = (
                Components::zeros(3),
                Components::zeros(3),
                Components::zeros(3),
            );
            p.load(pos);
            v.load(vel);
            add_external_forces(forces, 0.5, 3, &p, &v, &share, &mass, anchor, &mut out);
            [out.get(0), out.get(1), out.get(2)]
        };
        let delta = 1e-6;
        let mut d = [[[Mat3::zeros(); 3]; 2]; 3];
        for j in 0..3 {
            for axis in 0..3 {
                for (wrt, state) in [(0, &pos), (1, &vel)] {
                    let (mut plus, mut minus) = (*state, *state);
                    plus[j][axis] += delta;
                    minus[j][axis] -= delta;
                    let (fp, fm) = if wrt == 0 {
                        (total(&plus, &vel), total(&minus, &vel))
                    } else {
                        (total(&pos, &plus), total(&pos, &minus))
                    };
                    for i in 0..3 {
                        let column = (fp[i] - fm[i]) / (2.0 * delta);
                        d[i][wrt][j].set_column(axis, &column);
                    }
                }
            }
        }
        d
    }

    #[test]
    fn each_force_states_its_jacobian_and_the_state_agrees() {
        let constants = vec![("k".to_string(), 0.3)];
        let expression =
            |text: &str| Component::of(Expression::parse(text, &FORCE_INPUTS, &constants).unwrap());
        let terms = [
            Force::Uniform {
                per_length: Vec3::new(0.1, -0.2, 0.3),
            },
            Force::Gravity {
                acceleration: Vec3::new(9.81, 0.0, 1.0),
            },
            Force::LinearDrag { coefficient: 0.7 },
            Force::SolarPressure {
                width: 0.3,
                reflectivity: 0.5,
                sun: Vec3::new(0.0, 0.6, 0.8),
                pressure: 1.0,
            },
            Force::Expression(Box::new([
                expression("k"),
                expression("2*k"),
                expression("0"),
            ])),
            Force::Expression(Box::new([
                expression("-k*vy"),
                expression("x*t"),
                expression("0"),
            ])),
        ];
        let share = [0.05, 0.1, 0.1];
        for force in &terms {
            let d = differentiated(force);
            let largest = d
                .iter()
                .flatten()
                .flatten()
                .map(|v| v.amax())
                .fold(0.0, f64::max);
            match force.jacobian() {
                ForceJacobian::Zero => assert_eq!(largest, 0.0, "{force:?}"),
                ForceJacobian::Damping { per_length } => {
                    for (i, [by_position, by_velocity]) in d.iter().enumerate() {
                        for (j, (wrt_x, wrt_v)) in by_position.iter().zip(by_velocity).enumerate() {
                            let expected = if i == j {
                                Mat3::identity() * (-per_length * share[i])
                            } else {
                                Mat3::zeros()
                            };
                            assert!((wrt_v - expected).amax() < 1e-9, "{force:?}");
                            assert!(wrt_x.amax() < 1e-9, "{force:?}");
                        }
                    }
                }
                // left out of the Newton matrix, and so only where the force
                // does depend on the state
                ForceJacobian::Omitted { why } => assert!(largest > 1e-3, "{force:?}: {why}"),
            }
        }
    }

    #[test]
    fn a_blade_facing_the_sun_feels_p_times_one_plus_rho() {
        let sun = Vec3::new(0.0, 0.0, 1.0);
        for rho in [0.0, 0.5, 1.0] {
            let f = solar_pressure_per_area(&Vec3::new(0.0, 0.0, -1.0), &sun, 2.0, rho);
            assert!((f - Vec3::new(0.0, 0.0, -2.0 * (1.0 + rho))).norm() < 1e-15);
        }
        // edge-on: nothing; at 60° with ρ = 1: 2p·cos²θ along the normal
        let edge = solar_pressure_per_area(&Vec3::new(1.0, 0.0, 0.0), &sun, 2.0, 1.0);
        assert!(edge.norm() < 1e-15);
        let n = Vec3::new(3f64.sqrt() / 2.0, 0.0, 0.5);
        let f = solar_pressure_per_area(&n, &sun, 2.0, 1.0);
        assert!((f + n * (2.0 * 2.0 * 0.25)).norm() < 1e-15);
    }
}
