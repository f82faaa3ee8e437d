//! A stiff-capable integrator: Alexander's two-stage, second-order, L-stable
//! SDIRK method (Alexander 1977; Hairer & Wanner, *Solving ODEs II*, IV.6),
//! `γ = 1 − 1/√2`,
//!
//! ```text
//!   γ  | γ      0
//!   1  | 1 − γ  γ        (stiffly accurate: y_{n+1} is the second stage)
//! ```
//!
//! Each stage solves `A = a(t_s, X(A), V(A))` for the stage accelerations `A`,
//! with `V = v_k + hγ·A`, `X = x_k + hγ·v_k + (hγ)²·A` (`x_k`, `v_k` the known
//! part of the stage), by Newton's method. The iteration matrix
//! `I − hγ·∂a/∂v − (hγ)²·∂a/∂x` of the thread is block-tridiagonal (3×3
//! blocks, the links of the chain) and is factored by the block Thomas
//! algorithm, O(n), at each stage's first guess (once per step was measured:
//! on the paper's case at h = 10 ms the second stage then took 3.1 iterations
//! on average instead of 2.2, and more time). With a spacecraft
//! the body's `Ω̇` is one more unknown, coupled to every node (the Euler and
//! Coriolis terms) and to the boundary link (the torque): a bordered system,
//! solved exactly with one more back-substitution per iteration (Schur
//! complement), so the Newton iteration is the full one except that the
//! matrix is frozen over the stage (refactored when the iteration contracts
//! slowly), and damped where a stiff link is much shorter than the update.
//!
//! L-stability damps the axial vibration of a stiff chain (the link stretch
//! follows its quasi-static value) instead of resolving it: the step is then
//! bounded by accuracy of the slow transverse motion, not by `√c`.

use crate::integrate::chain_solve::ChainFactor;
use crate::math::{Mat3, Real, Vec3};
use crate::model::Model;
use crate::model::dynamics::{
    VectorRhs, chain_jacobian, inertial_jacobian, inertial_spin_derivatives, spin_acceleration_row,
};
use crate::model::links::{BoundaryEnds, LinkJacobian, boundary_geometry};
use crate::model::state::{Rates, State};

/// `γ = 1 − 1/√2`.
const GAMMA: Real = 1.0 - std::f64::consts::FRAC_1_SQRT_2;

/// An iteration whose update shrinks by less than this factor refactors its matrix.
const REFACTOR_CONTRACTION: Real = 0.1;

/// The largest move of a node in one Newton update, as a fraction of its shortest link.
const MAX_UPDATE_PER_LINK: Real = 0.25;

/// When the Newton iteration of a stage stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonSettings {
    /// The iteration has converged when its last update moved no node by more
    /// than `tolerance·L` [m]. (The unknowns are in effect the stage
    /// positions: `X = x_k + hγ·v_k + (hγ)²·A`; a velocity criterion would
    /// sit under the round-off floor of stiff links, `c·ulp(x)/m`.)
    pub tolerance: Real,
    /// Iterations per stage before the step is declared failed.
    pub max_iterations: u32,
}

/// A stage whose Newton iteration did not converge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonFailure {
    /// Stage (1 or 2).
    pub stage: u32,
    /// Iterations made.
    pub iterations: u32,
    /// The last update's largest node displacement [m] (may be non-finite).
    pub last_update: Real,
}

/// Counts of the Newton iterations so far.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NewtonStats {
    /// Stages solved.
    pub stages: u64,
    /// Iterations over all stages.
    pub iterations: u64,
    /// The most iterations one stage took.
    pub max_iterations: u32,
    /// Factorisations beyond the one per step (slow contraction).
    pub refactorisations: u64,
}

/// Preallocated workspace of the SDIRK stepper; one per run.
#[derive(Debug, Clone)]
pub struct Sdirk2 {
    settings: NewtonSettings,
    /// The stage being solved (positions, velocities, spin rate).
    stage: StageState,
    /// Known part of the stage: positions, velocities.
    known_pos: Vec<Vec3>,
    known_vel: Vec<Vec3>,
    /// Stage accelerations `A` (the unknowns), and the first stage's velocities.
    acc: Vec<Vec3>,
    /// `A` at the start of the step (the last stage of the previous one).
    start_acc: Vec<Vec3>,
    first_vel: Vec<Vec3>,
    rates: Rates,
    rhs: VectorRhs,
    links: Vec<LinkJacobian>,
    factor: ChainFactor,
    /// Right-hand sides / solutions of the two solves of an iteration.
    residual: Vec<Vec3>,
    spin_column: Vec<Vec3>,
    /// `∂Ω̇/∂A` of the boundary node, with a spacecraft.
    torque_row: Vec3,
    stats: NewtonStats,
}

impl Sdirk2 {
    /// A workspace for states shaped like `like`.
    pub fn new(like: &State, settings: NewtonSettings) -> Sdirk2 {
        let n = like.nodes();
        let zeros = vec![Vec3::zeros(); n];
        Sdirk2 {
            settings,
            stage: StageState {
                pos: zeros.clone(),
                vel: zeros.clone(),
                spin_rate: 0.0,
            },
            known_pos: zeros.clone(),
            known_vel: zeros.clone(),
            acc: zeros.clone(),
            start_acc: zeros.clone(),
            first_vel: zeros.clone(),
            rates: Rates::new(n),
            rhs: VectorRhs::new(n),
            links: vec![LinkJacobian::ZERO; n],
            factor: ChainFactor::new(n),
            residual: zeros.clone(),
            spin_column: zeros,
            torque_row: Vec3::zeros(),
            stats: NewtonStats::default(),
        }
    }

    /// The Newton counts so far.
    pub fn stats(&self) -> NewtonStats {
        self.stats
    }

    /// Advances `state` from `t` to `t + h` [s] with `descended` nodes off the bobbin.
    ///
    /// `SPINNING` must equal `model.spacecraft.is_some()`. On failure `state`
    /// is left unchanged.
    pub fn step<const SPINNING: bool>(
        &mut self,
        model: &Model,
        t: Real,
        h: Real,
        descended: usize,
        state: &mut State,
    ) -> Result<(), NewtonFailure> {
        let n = state.nodes();
        let hg = GAMMA * h;
        // Stage 1: the known part is the state; the guess is the last stage's
        // accelerations (the acceleration at this state, to the tolerance).
        state.pos.store(&mut self.known_pos);
        state.vel.store(&mut self.known_vel);
        self.start_acc.copy_from_slice(&self.acc);
        let guess = self.rates.spin_accel;
        self.factor::<SPINNING>(model, t + hg, hg, descended, state.spin_rate, guess);
        let stage_1 = Stage {
            t: t + hg,
            hg,
            descended,
            spin_rate_known: state.spin_rate,
            number: 1,
        };
        let spin_accel_1 = self
            .solve_stage::<SPINNING>(model, &stage_1, guess)
            .inspect_err(|_| self.restore_guess(guess))?;
        let spin_rate_1 = state.spin_rate + hg * spin_accel_1;
        // Stage 2: the known part is y + h(1−γ)·K1.
        self.first_vel.copy_from_slice(&self.stage.vel);
        let w = h * (1.0 - GAMMA);
        // The guess: A(t) extrapolated linearly through the step's start
        // (t) and the first stage (t + γh) to t + h.
        let extrapolate = 1.0 / GAMMA;
        for i in 0..n {
            let a1 = self.acc[i];
            self.known_pos[i] = state.pos.get(i) + w * self.first_vel[i];
            self.known_vel[i] = state.vel.get(i) + w * a1;
            self.acc[i] = self.start_acc[i] + (a1 - self.start_acc[i]) * extrapolate;
        }
        let spin_guess = guess + (spin_accel_1 - guess) * extrapolate;
        let stage_2 = Stage {
            t: t + h,
            hg,
            descended,
            spin_rate_known: state.spin_rate + w * spin_accel_1,
            number: 2,
        };
        self.factor::<SPINNING>(
            model,
            t + h,
            hg,
            descended,
            stage_2.spin_rate_known,
            spin_guess,
        );
        let spin_accel_2 = self
            .solve_stage::<SPINNING>(model, &stage_2, spin_guess)
            .inspect_err(|_| self.restore_guess(guess))?;
        // Stiffly accurate: the new state is the second stage.
        state.pos.load(&self.stage.pos);
        state.vel.load(&self.stage.vel);
        let spin_rate_2 = stage_2.spin_rate_known + hg * spin_accel_2;
        state.spin_angle += w * spin_rate_1 + hg * spin_rate_2;
        state.spin_rate = spin_rate_2;
        self.rates.spin_accel = spin_accel_2;
        Ok(())
    }

    /// After a failed step: the guesses of the step's start again (a failed
    /// iteration may have left them far off, or non-finite), for the retry.
    fn restore_guess(&mut self, spin_accel: Real) {
        self.acc.copy_from_slice(&self.start_acc);
        self.rates.spin_accel = spin_accel;
    }

    /// Forms the stage `X, V, Ω` from the known part and the unknowns `A`, `Ω̇`.
    fn form_stage(&mut self, hg: Real, spin_rate_known: Real, spin_accel: Real) {
        let hg2 = hg * hg;
        for i in 0..self.acc.len() {
            let a = self.acc[i];
            self.stage.vel[i] = self.known_vel[i] + hg * a;
            self.stage.pos[i] = self.known_pos[i] + hg * self.known_vel[i] + hg2 * a;
        }
        self.stage.spin_rate = spin_rate_known + hg * spin_accel;
    }

    /// Assembles and factors the iteration matrix at the current guess of a stage.
    fn factor<const SPINNING: bool>(
        &mut self,
        model: &Model,
        t_stage: Real,
        hg: Real,
        descended: usize,
        spin_rate_known: Real,
        spin_accel: Real,
    ) {
        self.form_stage(hg, spin_rate_known, spin_accel);
        let b = descended - 1;
        let anchor = chain_jacobian(
            model,
            t_stage,
            descended,
            &self.stage.pos,
            &self.stage.vel,
            &mut self.links,
        );
        let hg2 = hg * hg;
        for (s, j) in self.factor.couplings_mut(b).iter_mut().zip(&self.links) {
            *s = j.wrt_position * hg2 + j.wrt_velocity * hg;
        }
        // ∂a/∂x and ∂a/∂v of the centrifugal, Euler (at the guessed Ω̇) and
        // Coriolis terms, and of the forces' isotropic damping: ∂F/∂v = −k·share·I.
        let inertial = match (SPINNING, &model.spacecraft) {
            (true, Some(sc)) => {
                let (by_position, by_velocity) =
                    inertial_jacobian(sc, self.stage.spin_rate, spin_accel);
                by_position * hg2 + by_velocity * hg
            }
            _ => Mat3::zeros(),
        };
        let drag = model.damping_per_length();
        // Rows scaled by the node masses: m_i·(I − hγ·∂a_i/∂v_i − (hγ)²·∂a_i/∂x_i).
        self.factor.factor(b, |i, coupling| {
            let m = model.mass[i];
            let mut pivot = Mat3::identity() * (m + hg * drag * model.share[i]) + coupling;
            if SPINNING {
                pivot -= inertial * m;
            }
            pivot
        });
        if SPINNING {
            let sc = model
                .spacecraft
                .as_ref()
                .expect("SPINNING requires a spacecraft");
            self.torque_row = spin_acceleration_row(sc, &anchor, self.factor.coupling(b));
        }
    }

    /// The factor (≤ 1) of the Newton update in `residual` that moves no
    /// descended node by more than [`MAX_UPDATE_PER_LINK`] of its shortest link
    /// (the boundary link measured to its anchor, at least `ε`).
    fn update_damping(&self, model: &Model, t_stage: Real, hg: Real, b: usize) -> Real {
        let hg2 = hg * hg;
        let pos = &self.stage.pos;
        let k = model.bobbin.law.kinematics(t_stage);
        let ends = BoundaryEnds::of(b + 1, pos, &self.stage.vel);
        let anchor = boundary_geometry(model, b + 1, k.phi, k.phi_dot, &ends)
            .map_or(Vec3::repeat(Real::INFINITY), |g| g.anchor);
        let mut damping: Real = 1.0;
        let mut previous_link = Real::INFINITY;
        for i in 0..=b {
            let next_link = if i < b {
                (pos[i + 1] - pos[i]).norm()
            } else {
                (anchor - pos[b]).norm().max(model.thread.epsilon)
            };
            let reach = MAX_UPDATE_PER_LINK * previous_link.min(next_link);
            let displacement = hg2 * self.residual[i].norm();
            if displacement > reach {
                damping = damping.min(reach / displacement);
            }
            previous_link = next_link;
        }
        damping
    }

    /// Newton's method on one stage; on return `acc` and `stage` hold the
    /// solution. Returns the stage's `Ω̇`.
    fn solve_stage<const SPINNING: bool>(
        &mut self,
        model: &Model,
        stage: &Stage,
        mut spin_accel: Real,
    ) -> Result<Real, NewtonFailure> {
        let n = self.acc.len();
        let b = stage.descended - 1;
        let hg = stage.hg;
        let mut last_update = Real::NAN;
        let mut previous_update = Real::NAN;
        for iteration in 1..=self.settings.max_iterations {
            // A slowly contracting iteration (the geometry moved away from the
            // matrix's: a short or slack link, a kink) gets the matrix of the
            // current iterate: the full Newton method from there on.
            let contracting = last_update < REFACTOR_CONTRACTION * previous_update;
            if iteration > 2 && !contracting {
                self.factor::<SPINNING>(
                    model,
                    stage.t,
                    hg,
                    stage.descended,
                    stage.spin_rate_known,
                    spin_accel,
                );
                self.stats.refactorisations += 1;
            }
            previous_update = last_update;
            self.form_stage(hg, stage.spin_rate_known, spin_accel);
            self.rhs.evaluate::<SPINNING>(
                model,
                stage.t,
                stage.descended,
                &self.stage.pos,
                &self.stage.vel,
                self.stage.spin_rate,
                &mut self.rates,
            );
            // Nodes on the bobbin: a(t) does not depend on the state, so one
            // update is exact.
            let mut update = 0.0f64;
            for i in stage.descended..n {
                update = update.max((self.rates.acc[i] - self.acc[i]).amax());
                self.acc[i] = self.rates.acc[i];
            }
            // The chain, rows scaled by m_i: right-hand side m·(a − A).
            for i in 0..=b {
                self.residual[i] = (self.rates.acc[i] - self.acc[i]) * model.mass[i];
            }
            let spin_update = if SPINNING {
                let sc = model
                    .spacecraft
                    .as_ref()
                    .expect("SPINNING requires a spacecraft");
                let spin_residual = spin_accel - self.rates.spin_accel;
                let omega = self.stage.spin_rate;
                for i in 0..=b {
                    // the columns of Ω̇ (the Euler term) and of Ω (centrifugal
                    // and Coriolis, through Ω = Ω_known + hγ·Ω̇), scaled by m_i
                    let (g, by_spin_rate) = inertial_spin_derivatives(
                        sc,
                        &self.stage.pos[i],
                        &self.stage.vel[i],
                        omega,
                    );
                    let m = model.mass[i];
                    self.residual[i] += g * (spin_residual * m);
                    self.spin_column[i] = (g + by_spin_rate * hg) * m;
                }
                self.factor
                    .solve_pair(b, &mut self.residual, &mut self.spin_column);
                let q = &self.torque_row;
                let spin_update = (q.dot(&self.residual[b]) - spin_residual)
                    / (1.0 - q.dot(&self.spin_column[b]));
                for i in 0..=b {
                    self.residual[i] += self.spin_column[i] * spin_update;
                }
                spin_update
            } else {
                self.factor.solve(b, &mut self.residual);
                0.0
            };
            // Damped Newton: no node moves by more than a quarter of its
            // shortest link in one update. A stiff link much shorter than the
            // update (the boundary link just after a descent) is the case where
            // the linearisation's basin is small: the length is quadratic in a
            // sideways move.
            let damping = self.update_damping(model, stage.t, hg, b);
            for i in 0..=b {
                update = update.max(self.residual[i].amax());
                self.acc[i] += self.residual[i] * damping;
            }
            spin_accel += spin_update * damping;
            // Converged when the full Newton step (not the damped one: a
            // damped step is short because the iterate is far) moves no node
            // by more than the tolerance, and, after the first, when the
            // steps' contraction θ says what is left, θ/(1 − θ) of the last
            // (Hairer & Wanner II, IV.8), is within it too: a stagnating
            // iteration (θ near or over 1, e.g. on round-off) is not converged.
            last_update = hg * hg * update;
            let tolerance = self.settings.tolerance * model.thread.length;
            let theta = last_update / previous_update;
            let left = if iteration == 1 || last_update == 0.0 {
                last_update
            } else if theta < 1.0 {
                last_update.max(theta / (1.0 - theta) * last_update)
            } else {
                Real::INFINITY
            };
            if damping == 1.0 && left <= tolerance {
                self.stats.stages += 1;
                self.stats.iterations += u64::from(iteration);
                self.stats.max_iterations = self.stats.max_iterations.max(iteration);
                self.form_stage(hg, stage.spin_rate_known, spin_accel);
                return Ok(spin_accel);
            }
        }
        Err(NewtonFailure {
            stage: stage.number,
            iterations: self.settings.max_iterations,
            last_update,
        })
    }
}

/// A stage's positions, velocities and spin rate, one vector per node (the
/// layout of the chain's 3×3 blocks).
#[derive(Debug, Clone)]
struct StageState {
    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    spin_rate: Real,
}

/// One stage's fixed data.
#[derive(Debug, Clone, Copy)]
struct Stage {
    /// Stage time [s].
    t: Real,
    /// `hγ` [s].
    hg: Real,
    descended: usize,
    /// Known part of the stage's spin rate [rad/s].
    spin_rate_known: Real,
    /// 1 or 2.
    number: u32,
}
