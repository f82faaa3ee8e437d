//! The global error carried beside an implicit run (`run.error_estimate`):
//! each step takes the error of its start through the method's own stages,
//! linearised (`δY_i = δy_n + h·Σ_j a_ij·J_j·δY_j`, the stage Jacobians
//! `J_j` those of the stages' iteration matrices, solved with their
//! factorisations), and adds the local error of the step before, estimated
//! without the method: the residual of the step's ends against the
//! integral of a cubic through the accelerations at its ends and at the
//! two step starts before it (Gauss–Legendre, exact for the cubic),
//!
//! ```text
//!   le_x = x1 − x0 − h/2·(v0 + v1) − h²/12·(a0 − a1),   le_v = v1 − v0 − ∫ a
//! ```
//!
//! which is the step's local error to `O(h⁵)` (the integral of the defect
//! `p′ − f(p)` of the curve through the step's ends; Shampine's and Lang &
//! Verwer's estimate of the global error by its linearised equation
//! `e′ = J·e + defect`). That local error enters one step late, through
//! the next step's stages, so that its stiff part, which the L-stable
//! method damps (`R(∞) = 0`), is damped with it.
//!
//! Measured, and so built:
//! - The linearisation is the motion's: with only a spin rate's error of
//!   1e-6 rad/s at the start, the paper's heliogyro (n = 1000) ends with a
//!   carried error of 4.018e-8 rad/s, two runs 1e-6 rad/s apart at
//!   4.070e-8.
//! - `f` at the cubic's middle (Simpson's rule, the three-point Lobatto
//!   IIIA residual) sits off the stiff links' slow manifold: `c·δℓ` of the
//!   middle's stretch, 0.2 to 2.4 m/s of velocity defect a step on that
//!   blade, leaks sideways by the links' turn within the step; the carried
//!   error grew to 1.5 cm, a dv error estimated at 0.24 deg where it is
//!   0.00175 deg. The accelerations at step ends are on the manifold.
//! - A step that starts at a descent (or the run's start) starts off that
//!   manifold: the new boundary link is slack and `Ω̇` jumps. Its defect
//!   and its start's accelerations (1 to 500 m/s of velocity defect over
//!   the three steps that read them) are left out; one such step's alone
//!   put 3.5e-5 rad/s in the spin rate's error, the run's 1000 descents
//!   0.1 rad/s (where it is 4.7e-6).
//!   Without them the blade's dv error is estimated at 1.76e-3 deg RMS,
//!   against 1.75e-3 measured against the run at a hundredth of the
//!   tolerance.
//!
//! Products with `J` come from the links' Jacobians and the border's rows,
//! not from differences of the right-hand side: the stiff links' round-off
//! `c·ulp(x)` swamps a difference over a rotation-like error.

use super::{Dirk, Stage, known_part};
use crate::integrate::tableau::MAX_STAGES;
use crate::math::{Real, Vec3};
use crate::model::Model;
use crate::model::dynamics::{inertial_jacobian, inertial_spin_derivatives};
use crate::model::state::{Rates, Scalars, State, StateError};

/// The workspace of the error carried through a step.
#[derive(Debug, Clone)]
pub(super) struct Transport {
    /// The error at the step's start with the last local error carried
    /// in: positions [m], velocities [m/s], scalars.
    start_pos: Vec<Vec3>,
    start_vel: Vec<Vec3>,
    start_scalars: Scalars,
    /// Each stage's error of its velocities and accelerations, and of its
    /// scalars' rates.
    stage_vel: Vec<Vec<Vec3>>,
    stage_acc: Vec<Vec<Vec3>>,
    stage_rates: [Scalars; MAX_STAGES],
    /// The stage's error with its unknowns' part left out (`δx_k + hγ·δv_k`,
    /// `δv_k`), then the last stage's whole error.
    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    /// The last stage's error of the scalars.
    scalars: Scalars,
    /// The right-hand side at the step's start, where the last stage of
    /// the step before is not it.
    start_rates: Rates,
    /// The accelerations at the step's start [m/s²].
    start_acc: Vec<Vec3>,
    /// Up to [`EARLIER`] step starts before this step's, oldest first,
    /// with their accelerations in the slots of `earlier_acc`.
    earlier: Vec<Point>,
    earlier_acc: [Vec<Vec3>; EARLIER + 1],
    /// The end [s] and descended nodes of the step whose last stage's
    /// accelerations the stepper holds: `f` at the next step's start when
    /// that step starts there with those nodes.
    last_end: Option<(Real, usize)>,
    /// The start [s] of the last step that started at a descent.
    descent_at: Option<Real>,
}

impl Transport {
    /// A workspace for `nodes` nodes and `stages` stages.
    pub fn new(nodes: usize, stages: usize) -> Transport {
        let zeros = vec![Vec3::zeros(); nodes];
        Transport {
            start_pos: zeros.clone(),
            start_vel: zeros.clone(),
            start_scalars: Scalars::default(),
            stage_vel: vec![zeros.clone(); stages],
            stage_acc: vec![zeros.clone(); stages],
            stage_rates: [Scalars::default(); MAX_STAGES],
            pos: zeros.clone(),
            vel: zeros.clone(),
            scalars: Scalars::default(),
            start_rates: Rates::new(nodes),
            start_acc: zeros.clone(),
            earlier: Vec::with_capacity(EARLIER + 1),
            earlier_acc: std::array::from_fn(|_| zeros.clone()),
            last_end: None,
            descent_at: None,
        }
    }

    /// Takes the error of the step's start, `error` (its local error
    /// carried in), for the descended nodes `..=b`.
    pub fn begin(&mut self, error: &StateError, b: usize) {
        let (local_pos, local_vel, local_scalars) = &error.local;
        for k in 0..=b {
            self.start_pos[k] = error.pos[k] + local_pos[k];
            self.start_vel[k] = error.vel[k] + local_vel[k];
        }
        self.start_scalars = error.scalars.add(1.0, local_scalars);
    }

    /// Keeps the step's start, time `t` [s] with `Ω̇` = `spin_accel`
    /// [rad/s²], and its accelerations (`start_acc`, nodes `..=b`) among
    /// the earlier points, the oldest dropped.
    fn remember(&mut self, (t, spin_accel): (Real, Real), b: usize) {
        let earlier = &self.earlier;
        let slot = (0..=EARLIER)
            .find(|&s| earlier.iter().all(|p| p.slot != s))
            .expect("a slot more than the points");
        self.earlier_acc[slot][..=b].copy_from_slice(&self.start_acc[..=b]);
        self.earlier.push(Point {
            t,
            spin_accel,
            slot,
        });
        if self.earlier.len() > EARLIER {
            self.earlier.remove(0);
        }
    }
}

/// How many step starts before a step's own its local error's quadrature
/// reads: with the step's two ends, a cubic through four accelerations,
/// whose integral over the step is `O(h⁵)` off (under the local error of
/// sdirk3, `O(h⁴)`).
const EARLIER: usize = 2;

/// A step's start: its time [s] and `Ω̇` [rad/s²], its
/// accelerations in a slot of [`Transport::earlier_acc`].
#[derive(Debug, Clone, Copy)]
struct Point {
    t: Real,
    spin_accel: Real,
    slot: usize,
}

/// The weights `[w_{−2}, w_{−1}, w_0, w_1]` of the integral over a step
/// `[t0, t1]` of the polynomial through the accelerations at the step's
/// ends and at the `earlier` points (at most [`EARLIER`]; the weights of
/// the points missing are 0).
struct Quadrature;

impl Quadrature {
    fn over(earlier: &[Point], t0: Real, t1: Real) -> [Real; 4] {
        let h = t1 - t0;
        // three-point Gauss–Legendre on [t0, t1]: exact for the cubic
        let gauss = [
            (0.5 - 0.5 * (0.6 as Real).sqrt(), 5.0 / 18.0),
            (0.5, 8.0 / 18.0),
            (0.5 + 0.5 * (0.6 as Real).sqrt(), 5.0 / 18.0),
        ];
        let m = earlier.len();
        let mut times = [Real::NAN; 4];
        for (j, p) in earlier.iter().rev().enumerate() {
            times[1 - j] = p.t;
        }
        (times[2], times[3]) = (t0, t1);
        let taken = 2 - m..4;
        let mut weights = [0.0; 4];
        for &(x, g) in &gauss {
            let at = t0 + x * h;
            for j in taken.clone() {
                let lagrange: Real = taken
                    .clone()
                    .filter(|&l| l != j)
                    .map(|l| (at - times[l]) / (times[j] - times[l]))
                    .product();
                weights[j] += g * h * lagrange;
            }
        }
        weights
    }
}

impl Dirk {
    /// Carries the error through stage `i` of a step of `h` [s], just
    /// solved (`unknowns` its scalar unknowns), with its iteration matrix
    /// and the links' Jacobians still those of its last factorisation:
    ///
    /// ```text
    ///   (M − hγ·∂F/∂v − (hγ)²·∂F/∂x)·δA = ∂F/∂x·(δx_k + hγ·δv_k) + ∂F/∂v·δv_k
    /// ```
    ///
    /// (the Newton system with the error's known part as its right-hand
    /// side), bordered by `δΩ̇` as the iteration is.
    pub(super) fn carry_stage<const SPINNING: bool>(
        &mut self,
        model: &Model,
        stage: &Stage,
        (i, h): (usize, Real),
        unknowns: [Real; 2],
    ) {
        let Some(transport) = self.transport.as_deref_mut() else {
            return;
        };
        let tableau = self.tableau;
        let b = stage.descended - 1;
        let hg = stage.hg;
        let start = (&transport.start_pos[..], &transport.start_vel[..]);
        let stages = (&transport.stage_vel[..], &transport.stage_acc[..]);
        for k in 0..=b {
            let (pos, vel) = known_part(tableau, (i, h), start, stages, k);
            transport.pos[k] = pos + hg * vel;
            transport.vel[k] = vel;
        }
        let mut known = transport.start_scalars;
        for j in 0..i {
            known = known.add(h * tableau.a[i][j], &transport.stage_rates[j]);
        }
        let spin_rate_error = known.spin_rate();
        // the right-hand side, rows scaled by m_i: the links' force on node
        // k, P_k·(δX_{k+1} − δX_k) + P_{k−1}·(δX_{k−1} − δX_k) and the same
        // in δV (the boundary link's far end does not move with the state),
        // the forces' isotropic damping and the frame's terms
        let (pos, vel) = (&transport.pos, &transport.vel);
        let links = &self.links;
        let drag = model.damping_per_length();
        let frame = model.spacecraft.as_ref().filter(|_| SPINNING).map(|sc| {
            let omega = self.stage.scalars.spin_rate();
            (sc, omega, inertial_jacobian(sc, omega, unknowns[0]))
        });
        for k in 0..=b {
            let (next_pos, next_vel) = if k < b {
                (pos[k + 1], vel[k + 1])
            } else {
                (Vec3::zeros(), Vec3::zeros())
            };
            let mut force = links[k].wrt_position * (next_pos - pos[k])
                + links[k].wrt_velocity * (next_vel - vel[k]);
            if k > 0 {
                force += links[k - 1].wrt_position * (pos[k - 1] - pos[k])
                    + links[k - 1].wrt_velocity * (vel[k - 1] - vel[k]);
            }
            force -= vel[k] * (drag * model.share[k]);
            if let Some((sc, omega, (by_position, by_velocity))) = frame {
                let (_, by_spin_rate) =
                    inertial_spin_derivatives(sc, &self.stage.pos[k], &self.stage.vel[k], omega);
                let inertial =
                    by_position * pos[k] + by_velocity * vel[k] + by_spin_rate * spin_rate_error;
                force += inertial * model.mass[k];
            }
            self.residual[k] = force;
        }
        let spin_accel_error = self.border.carry::<SPINNING>(
            model,
            &links[b],
            (&pos[b], &vel[b], spin_rate_error),
            &self.factor,
            &mut self.residual,
            (b, hg),
        );
        for k in 0..=b {
            let acc = self.residual[k];
            transport.stage_acc[i][k] = acc;
            transport.stage_vel[i][k] = transport.vel[k] + hg * acc;
            // the stage's whole error: the last stage's is the step's
            transport.pos[k] += hg * hg * acc;
            transport.vel[k] += hg * acc;
        }
        let unknowns = [spin_accel_error, 0.0];
        transport.scalars = known.formed(hg, unknowns);
        transport.stage_rates[i] = Scalars::default().with_spin_rate(spin_accel_error);
    }

    /// Ends the error's carriage through the step from `t` over `h` [s]
    /// with `descended` nodes off, from the start in `start_pos`,
    /// `start_vel`, `start_scalars` (with the scalar accelerations at the
    /// start and at the end, `start_accel`, `end_accel`) to `end` (the last
    /// stage's accelerations in `acc`): the step's error into `error`, with
    /// the step's local error to carry into the next ([`StateError::local`]).
    pub(super) fn end_transport<const SPINNING: bool>(
        &mut self,
        model: &Model,
        (t, h, descended): (Real, Real, usize),
        start_scalars: &Scalars,
        (start_accel, end_accel): ([Real; 2], [Real; 2]),
        end: &State,
        error: &mut StateError,
    ) {
        let Some(transport) = self.transport.as_deref_mut() else {
            return;
        };
        let b = descended - 1;
        error.pos[..=b].copy_from_slice(&transport.pos[..=b]);
        error.vel[..=b].copy_from_slice(&transport.vel[..=b]);
        error.scalars = Scalars::default().with_spin_rate(transport.scalars.spin_rate());
        // f at the start: the last stage's of the step before, where that
        // step ended here with these nodes (not after a descent, a rejected
        // step or a halving's retry)
        let at_start = transport.last_end == Some((t, descended));
        // a step that starts at a descent (or at the run's start), its
        // retries and its first half too, starts off the slow manifold
        match transport.last_end {
            None => transport.descent_at = Some(t),
            Some((end, before)) if end == t && before != descended => {
                transport.descent_at = Some(t);
            }
            _ => {}
        }
        transport.last_end = Some((t + h, descended));
        let (local_pos, local_vel, local_scalars) = &mut error.local;
        if transport.descent_at == Some(t) {
            // its defect is the stiff transient's (the new boundary link
            // starts slack, Ω̇ jumps), which the method damps: none is
            // taken, nor its start's accelerations for the next
            transport.earlier.clear();
            local_pos[..=b].fill(Vec3::zeros());
            local_vel[..=b].fill(Vec3::zeros());
            *local_scalars = Scalars::default();
            return;
        }
        let start_spin_accel = if at_start {
            transport.start_acc[..=b].copy_from_slice(&self.start_acc[..=b]);
            start_accel[0]
        } else {
            self.rhs.evaluate::<SPINNING>(
                model,
                t,
                descended,
                &self.start_pos,
                &self.start_vel,
                start_scalars,
                &mut transport.start_rates,
            );
            let rates = &transport.start_rates;
            transport.start_acc[..=b].copy_from_slice(&rates.acc[..=b]);
            rates.spin_accel
        };
        // the earlier step starts since the descent, before this step
        transport.earlier.retain(|p| p.t < t);
        let earlier = &transport.earlier;
        let w = Quadrature::over(earlier, t, t + h);
        let (x0, v0, a0) = (&self.start_pos, &self.start_vel, &transport.start_acc);
        let (x1, v1, a1) = (&self.stage.pos, &self.stage.vel, &self.acc);
        for k in 0..=b {
            let mut integral = a0[k] * w[2] + a1[k] * w[3];
            for (j, p) in earlier.iter().rev().enumerate() {
                integral += transport.earlier_acc[p.slot][k] * w[1 - j];
            }
            local_pos[k] =
                x1[k] - x0[k] - (v0[k] + v1[k]) * (h / 2.0) - (a0[k] - a1[k]) * (h * h / 12.0);
            local_vel[k] = v1[k] - v0[k] - integral;
        }
        let mut integral = start_spin_accel * w[2] + end_accel[0] * w[3];
        for (j, p) in earlier.iter().rev().enumerate() {
            integral += p.spin_accel * w[1 - j];
        }
        *local_scalars = Scalars::default()
            .with_spin_rate(end.scalars().spin_rate() - start_scalars.spin_rate() - integral);
        transport.remember((t, start_spin_accel), b);
    }
}
