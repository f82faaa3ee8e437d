//! Stiff-capable integrators: singly diagonally implicit Runge–Kutta methods
//! (SDIRK), stiffly accurate and L-stable, each with an embedded pair for a
//! local error estimate (the tableaus: [`crate::integrate::tableau`]).
//!
//! - `sdirk2`: Alexander's two-stage, second-order method (Alexander 1977;
//!   Hairer & Wanner, *Solving ODEs II*, IV.6), `γ = 1 − 1/√2`, with the
//!   first-order embedding `ŷ = y + h·K1`;
//! - `sdirk3`: Alexander's three-stage, third-order method, `γ ≈ 0.4359`,
//!   with a second-order embedding on its first two stages.
//!
//! ```text
//!   sdirk2:  γ  | γ      0
//!            1  | 1 − γ  γ        (stiffly accurate: y_{n+1} is the last stage)
//! ```
//!
//! Each implicit stage solves `A = a(t_s, X(A), V(A))` for the stage accelerations `A`,
//! with `V = v_k + hγ·A`, `X = x_k + hγ·v_k + (hγ)²·A` (`x_k`, `v_k` the known
//! part of the stage, `x_n + h·Σ a_ij·V_j` and `v_n + h·Σ a_ij·A_j` over the
//! earlier stages), by Newton's method. The iteration matrix
//! `I − hγ·∂a/∂v − (hγ)²·∂a/∂x` of the thread is block-tridiagonal (3×3
//! blocks, the links of the chain) and is factored by block elimination
//! from both ends ([`ChainFactor`]), O(n), at each stage's first guess
//! (once per step was measured, and measured again with the LU-solved
//! Schur complements: on the paper's heliogyro at n = 100 and h = 10 ms,
//! 3.05 iterations a stage instead of 2.64 and 8 269 refactorisations
//! instead of 2 561; on paper-stiffness at c = 1e9, 3 567 steps, 474 of
//! them rejected, instead of 1 620 and 4). With a spacecraft
//! the body's `Ω̇` is one more unknown, coupled to every node (the Euler and
//! Coriolis terms) and to the boundary link (the torque): a bordered system,
//! solved exactly with one more back-substitution per iteration (Schur
//! complement), so the Newton iteration is the full one except that the
//! matrix is frozen over the stage (refactored when the iteration contracts
//! slowly), and damped where a stiff link is much shorter than the update.
//! A dynamic reel's `φ̈` borders the system the same way: it is coupled to
//! the boundary node (through the link, whose rest length and far end's
//! velocity move with the reel, and on a spiral its far end) and to `Ω̇`; its column and row are the boundary link's
//! derivatives by the reel's angle and rate ([`reel_coupling`]), and the two
//! scalar unknowns are found from a 2×2 Schur complement, so that the stiff
//! vibration of the reel against the link is as implicit as the chain's.
//!
//! L-stability damps the axial vibration of a stiff chain (the link stretch
//! follows its quasi-static value) instead of resolving it: the step is then
//! bounded by accuracy of the slow transverse motion, not by `√c`.

use crate::integrate::ErrorNorm;
use crate::integrate::chain_solve::ChainFactor;
use crate::integrate::tableau::{MAX_STAGES, Tableau};
use crate::math::{Mat3, Real, Vec3};
use crate::model::Model;
use crate::model::dynamics::{
    ReelCoupling, VectorRhs, chain_jacobian, inertial_jacobian, inertial_spin_derivatives,
    reel_coupling, spin_acceleration_row,
};
use crate::model::energy::{self, Work};
use crate::model::links::{BoundaryEnds, LinkJacobian, boundary_geometry};
use crate::model::metrics;
use crate::model::state::{Components, Rates, State};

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
    /// Stage (1-based).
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

impl NewtonStats {
    /// Mean iterations a stage (`None` before the first stage).
    pub fn mean_iterations(&self) -> Option<Real> {
        (self.stages > 0).then(|| self.iterations as Real / self.stages as Real)
    }
}

/// How much larger a run's global error comes out than the local error its
/// steps are held to: `integrator.tolerance` states the global error (Δυ's
/// RMS error in rad), and each step's local error is held to
/// `tolerance / LOCAL_ERROR_DIVISOR` of the scales. On the paper-stiffness
/// study (c = 1e9) Δυ's RMS error was 99 to 118 × the local tolerance for
/// sdirk2 and 92 to 266 × for sdirk3 where the tolerance sets the steps
/// (local tolerances 1e-6 to 1e-10), and 4 to 53 × at the loose end, where the scene's
/// own limits (a quarter turn a step, a restart at each descent) set them.
pub const LOCAL_ERROR_DIVISOR: Real = 100.0;

/// The scales of a local error estimate: a component's error counts against
/// `tolerance / LOCAL_ERROR_DIVISOR · max(scale, |y|)` (relative, with an
/// absolute floor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorScales {
    /// `integrator.tolerance`: the global error asked of the run (relative).
    pub tolerance: Real,
    /// The local error each step is held to (relative):
    /// `tolerance / LOCAL_ERROR_DIVISOR`.
    pub local_tolerance: Real,
    /// Position floor [m].
    pub position: Real,
    /// Spin-rate floor [rad/s].
    pub spin_rate: Real,
    /// A dynamic reel's angle floor [rad] (0 under a prescribed law: the
    /// angle is not integrated).
    pub reel_angle: Real,
    /// What is held besides the positions (with a spacecraft).
    pub norm: ErrorNorm,
}

impl ErrorScales {
    /// The scales of `integrator.tolerance` on `model`: positions by the
    /// thread's length `L`, the spin rate by `|Ω0|` (by the rate that moves
    /// the tip by `L` a second when `Ω0 = 0`), a dynamic reel's angle by
    /// the turn that pays `L` out at the outer radius, `L/R`; `norm` as given.
    pub fn of(model: &Model, tolerance: Real, norm: ErrorNorm) -> ErrorScales {
        let length = model.thread.length;
        ErrorScales {
            tolerance,
            local_tolerance: tolerance / LOCAL_ERROR_DIVISOR,
            position: length,
            spin_rate: model.spacecraft.as_ref().map_or(0.0, |sc| {
                if sc.spin_rate != 0.0 {
                    sc.spin_rate.abs()
                } else {
                    length / (sc.hub_offset + length)
                }
            }),
            reel_angle: model
                .bobbin
                .law
                .reel()
                .map_or(0.0, |_| length / model.winding.outer_radius),
            norm,
        }
    }

    /// The same scales at a tolerance `divisor` times tighter. The local
    /// tolerance is divided too, after the hundred (so the default's
    /// companion holds 1e-4 / 100 / 10 = 1e-7, bitwise the 1e-6 / 10 it held
    /// when the tolerance was the local error).
    pub fn tighter(self, divisor: Real) -> ErrorScales {
        ErrorScales {
            tolerance: self.tolerance / divisor,
            local_tolerance: self.local_tolerance / divisor,
            ..self
        }
    }
}

/// Preallocated workspace of an SDIRK stepper; one per run.
#[derive(Debug, Clone)]
pub struct Dirk {
    tableau: &'static Tableau,
    settings: NewtonSettings,
    /// The stage being solved (positions, velocities, spin rate, reel).
    stage: StageState,
    /// The step's start: positions, velocities.
    start_pos: Vec<Vec3>,
    start_vel: Vec<Vec3>,
    /// Known part of the stage: positions, velocities.
    known_pos: Vec<Vec3>,
    known_vel: Vec<Vec3>,
    /// Stage accelerations `A` (the unknowns).
    acc: Vec<Vec3>,
    /// `A` at the start of the step (the last stage of the previous one).
    start_acc: Vec<Vec3>,
    /// Each solved stage's velocities and accelerations (`K_j`), and its
    /// body's and reel's rates and accelerations.
    stage_vel: Vec<Vec<Vec3>>,
    stage_acc: Vec<Vec<Vec3>>,
    stage_scalars: [StageScalars; MAX_STAGES],
    /// The last step's size [s] and descended nodes, for its error estimate.
    last_step: Real,
    last_descended: usize,
    rates: Rates,
    rhs: VectorRhs,
    links: Vec<LinkJacobian>,
    factor: ChainFactor,
    /// Right-hand sides / solutions of the two solves of an iteration.
    residual: Vec<Vec3>,
    spin_column: Vec<Vec3>,
    /// `∂Ω̇/∂A` of the boundary node, with a spacecraft.
    torque_row: Vec3,
    /// A dynamic reel's border of the iteration matrix.
    reel: ReelBorder,
    stats: NewtonStats,
    /// Each descended node's reach [m]: [`MAX_UPDATE_PER_LINK`] of its
    /// shortest link.
    reach: Vec<Real>,
    /// The energy account's power at each solved stage [W], and the stage
    /// state component by component for it (with the forces' scratch).
    stage_power: [Work; MAX_STAGES],
    energy_buffers: [Components; 3],
}

impl Dirk {
    /// A workspace of `tableau` for states shaped like `like`.
    pub fn new(tableau: &'static Tableau, like: &State, settings: NewtonSettings) -> Dirk {
        let n = like.nodes();
        let zeros = vec![Vec3::zeros(); n];
        Dirk {
            tableau,
            settings,
            stage: StageState {
                pos: zeros.clone(),
                vel: zeros.clone(),
                spin_rate: 0.0,
                reel_angle: 0.0,
                reel_rate: 0.0,
            },
            start_pos: zeros.clone(),
            start_vel: zeros.clone(),
            known_pos: zeros.clone(),
            known_vel: zeros.clone(),
            acc: zeros.clone(),
            start_acc: zeros.clone(),
            stage_vel: vec![zeros.clone(); tableau.stages],
            stage_acc: vec![zeros.clone(); tableau.stages],
            stage_scalars: [StageScalars::default(); MAX_STAGES],
            last_step: 0.0,
            last_descended: 0,
            rates: Rates::new(n),
            rhs: VectorRhs::new(n),
            links: vec![LinkJacobian::ZERO; n],
            factor: ChainFactor::new(n),
            residual: zeros.clone(),
            spin_column: zeros.clone(),
            torque_row: Vec3::zeros(),
            reel: ReelBorder {
                coupling: ReelCoupling::ZERO,
                column: zeros,
                spin: 0.0,
                row: Vec3::zeros(),
                own: 0.0,
            },
            stats: NewtonStats::default(),
            reach: vec![0.0; n],
            stage_power: [Work::default(); MAX_STAGES],
            energy_buffers: std::array::from_fn(|_| Components::zeros(n)),
        }
    }

    /// The Newton counts so far.
    pub fn stats(&self) -> NewtonStats {
        self.stats
    }

    /// Nodes `left` (0-based) left the bobbin where the last step ended:
    /// the next step's first guess of each, its acceleration, is its free
    /// neighbour's (the node before it: the velocity turn gives it that
    /// neighbour's direction of motion). The last stage's is the bobbin's
    /// acceleration, whose centripetal `r·φ̇²` toward the axis is gone once
    /// it moves free: on the paper's blade at c = 1e10 N/m in a fixed frame
    /// that guess put the new boundary node 2e-3 m off the straight line in
    /// a 0.45 s step, and Newton's iteration went from there in 12
    /// iterations to a root 4.7e-7 m off it (the compressed short link
    /// buckles), which the straight thread then kept as a sideways drift of
    /// 1.8e-6 m/s. (Projecting the centripetal part out instead leaves the
    /// round-off of the projection, which the iterations then shrink into
    /// subnormal numbers: 1.7 times the time per node-step measured.)
    pub fn nodes_left(&mut self, left: std::ops::Range<usize>) {
        for i in left.start.max(1)..left.end {
            self.acc[i] = self.acc[i - 1];
        }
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
        let tableau = self.tableau;
        let n = state.nodes();
        let hg = tableau.gamma * h;
        state.pos.store(&mut self.start_pos);
        state.vel.store(&mut self.start_vel);
        self.start_acc.copy_from_slice(&self.acc);
        let start_guess = Border {
            spin_accel: self.rates.spin_accel,
            reel_accel: self.rates.reel_accel,
        };
        for i in 0..tableau.stages {
            // The known part: y_n + h·Σ_j a_ij·K_j.
            let mut known = Known {
                spin_rate: state.spin_rate,
                reel_angle: state.reel_angle,
                reel_rate: state.reel_rate,
            };
            if i == 0 {
                self.known_pos.copy_from_slice(&self.start_pos);
                self.known_vel.copy_from_slice(&self.start_vel);
            } else {
                for k in 0..n {
                    let mut pos = self.start_pos[k];
                    let mut vel = self.start_vel[k];
                    for j in 0..i {
                        let w = h * tableau.a[i][j];
                        pos += w * self.stage_vel[j][k];
                        vel += w * self.stage_acc[j][k];
                    }
                    self.known_pos[k] = pos;
                    self.known_vel[k] = vel;
                }
                for j in 0..i {
                    let w = h * tableau.a[i][j];
                    let earlier = &self.stage_scalars[j];
                    known.spin_rate += w * earlier.accel.spin_accel;
                    known.reel_angle += w * earlier.reel_rate;
                    known.reel_rate += w * earlier.accel.reel_accel;
                }
            }
            let guess = self.guess(i, start_guess);
            let stage = Stage {
                t: t + tableau.c[i] * h,
                hg,
                descended,
                known,
                number: i as u32 + 1,
            };
            self.limit_guess(model, &stage, guess);
            self.form_stage(hg, &stage.known, guess);
            self.factor::<SPINNING>(model, &stage, guess);
            let border = self
                .solve_stage::<SPINNING>(model, &stage, guess)
                .inspect_err(|_| self.restore_guess(start_guess))?;
            self.stage_vel[i].copy_from_slice(&self.stage.vel);
            self.stage_acc[i].copy_from_slice(&self.acc);
            self.stage_scalars[i] = StageScalars {
                spin_rate: self.stage.spin_rate,
                reel_rate: self.stage.reel_rate,
                accel: border,
            };
            if model.energy_account {
                self.stage_power[i] = self.power(model, stage.t, descended);
            }
        }
        // Stiffly accurate: the new state is the last stage.
        let last = tableau.stages - 1;
        state.pos.load(&self.stage.pos);
        state.vel.load(&self.stage.vel);
        let mut turn = 0.0;
        for j in 0..tableau.stages {
            turn += h * tableau.weight(j) * self.stage_scalars[j].spin_rate;
        }
        state.spin_angle += turn;
        if model.energy_account {
            for j in 0..tableau.stages {
                state.work = state.work.add(h * tableau.weight(j), &self.stage_power[j]);
            }
        }
        state.spin_rate = self.stage_scalars[last].spin_rate;
        if model.bobbin.law.reel().is_some() {
            state.reel_angle = self.stage.reel_angle;
            state.reel_rate = self.stage.reel_rate;
        }
        self.rates.spin_accel = self.stage_scalars[last].accel.spin_accel;
        self.rates.reel_accel = self.stage_scalars[last].accel.reel_accel;
        self.last_step = h;
        self.last_descended = descended;
        Ok(())
    }

    /// The bobbin's angle and rate [rad, rad/s] at the stage being solved
    /// (time `t` [s]): a dynamic reel's stage values, or the law's.
    fn stage_bobbin(&self, model: &Model, t: Real) -> (Real, Real) {
        if model.bobbin.law.reel().is_some() {
            (self.stage.reel_angle, self.stage.reel_rate)
        } else {
            let k = model.bobbin.law.kinematics(t);
            (k.phi, k.phi_dot)
        }
    }

    /// The energy account's power [W] at the stage just solved (time `t` [s]).
    fn power(&mut self, model: &Model, t: Real, descended: usize) -> Work {
        let bobbin = self.stage_bobbin(model, t);
        let [pos, vel, scratch] = &mut self.energy_buffers;
        pos.load(&self.stage.pos);
        vel.load(&self.stage.vel);
        energy::power(
            model,
            t,
            bobbin,
            descended,
            pos,
            vel,
            self.stage.spin_rate,
            scratch,
        )
    }

    /// The first guess of stage `i`'s `A` (into `acc`) and `Ω̇`, `φ̈`
    /// (returned): for the first stage, the last stage of the previous step
    /// (the acceleration at this state, to the tolerance); then extrapolated
    /// linearly in time through the last two known points, the step's start
    /// (`c = 0`, that same guess) and the stages solved.
    fn guess(&mut self, i: usize, start: Border) -> Border {
        let tableau = self.tableau;
        if i == 0 {
            return start;
        }
        // the earlier point: the start, or the stage before the last
        let (c0, a0, s0) = if i >= 2 {
            (
                tableau.c[i - 2],
                &self.stage_acc[i - 2],
                self.stage_scalars[i - 2].accel,
            )
        } else {
            (0.0, &self.start_acc, start)
        };
        let c1 = tableau.c[i - 1];
        let (a1, s1) = (&self.stage_acc[i - 1], self.stage_scalars[i - 1].accel);
        let extrapolate = (tableau.c[i] - c0) / (c1 - c0);
        for ((acc, a0), a1) in self.acc.iter_mut().zip(a0).zip(a1) {
            *acc = a0 + (a1 - a0) * extrapolate;
        }
        Border {
            spin_accel: s0.spin_accel + (s1.spin_accel - s0.spin_accel) * extrapolate,
            reel_accel: s0.reel_accel + (s1.reel_accel - s0.reel_accel) * extrapolate,
        }
    }

    /// The local error of the last step in the norm of `scales`: the
    /// embedded difference `e = h·Σ (b_j − b̂_j)·K_j`, filtered through the
    /// last stage's iteration matrix, `(I − hγ·J)⁻¹·e` (Shampine; Hairer &
    /// Wanner II, IV.8, (8.19)), so that the stiff links' components, which
    /// the method damps, do not count at their unfiltered size; then the
    /// largest over the descended nodes' positions (and the spin rate,
    /// unfiltered) of `|e| / (local·max(scale, |y|))`, `local` the scales'
    /// `local_tolerance` and `state` the
    /// step's result; the velocities' error enters through the positions'
    /// (`e′_x = e_x + hγ·e′_v`), not on its own. 1 is at the local tolerance.
    ///
    /// For `y = (x, v)`, `J = [[0, I], [K, D]]`: `(M − hγ·∂F/∂v −
    /// (hγ)²·∂F/∂x)·e′_v = M·e_v + hγ·(∂F/∂x)·e_x` (the chain's matrix, already
    /// factored; `∂F/∂x` from the links' Jacobians) and `e′_x = e_x + hγ·e′_v`.
    /// A dynamic reel's angle and rate are one more position and velocity
    /// of that system (its row and column those of the Newton iteration),
    /// its angle's error counted against `local·max(L/R, |φ|)`.
    ///
    /// With [`ErrorNorm::ThreadAngularMomentum`] (and a spacecraft) the
    /// blades' angular momentum about the spin axis, linearised in
    /// `(e′_x, e′_v)`, is held too, to `local·(J·|Ω| + N·Σ m|ρ||u|)`
    /// (at least `local·J` times the spin rate's scale).
    /// (The body's `J·δΩ` is left out: the embedded pair's torque balance
    /// cancels it against the blades' part, and the whole `δH` stayed under
    /// the local tolerance on a heavy tip whose run drifted 2.7e-4.)
    pub fn local_error(&mut self, model: &Model, scales: &ErrorScales, state: &State) -> Real {
        let tableau = self.tableau;
        let h = self.last_step;
        let hg = tableau.gamma * h;
        let b = self.last_descended - 1;
        // e_x into known_pos, M·e_v into residual (both free after the step)
        for k in 0..=b {
            let mut pos = Vec3::zeros();
            let mut vel = Vec3::zeros();
            for j in 0..tableau.stages {
                let w = h * tableau.error_weight(j);
                pos += w * self.stage_vel[j][k];
                vel += w * self.stage_acc[j][k];
            }
            self.known_pos[k] = pos;
            self.residual[k] = vel * model.mass[k];
        }
        let e_x = &self.known_pos;
        for k in 0..=b {
            // (∂F/∂x·e_x)_k: link k pulls node k by P_k·(e_{k+1} − e_k) (the
            // boundary link's far end does not move with the state), link
            // k − 1 by P_{k−1}·(e_{k−1} − e_k)
            let next = if k < b { e_x[k + 1] } else { Vec3::zeros() };
            let mut force = self.links[k].wrt_position * (next - e_x[k]);
            if k > 0 {
                force += self.links[k - 1].wrt_position * (e_x[k - 1] - e_x[k]);
            }
            self.residual[k] += force * hg;
        }
        let reel = model.bobbin.law.reel().is_some();
        let (mut reel_angle_error, mut reel_rate_error) = (0.0, 0.0);
        if reel {
            for j in 0..tableau.stages {
                let w = h * tableau.error_weight(j);
                reel_angle_error += w * self.stage_scalars[j].reel_rate;
                reel_rate_error += w * self.stage_scalars[j].accel.reel_accel;
            }
            let c = &self.reel.coupling;
            self.residual[b] += c.force_wrt_angle * (hg * reel_angle_error);
            reel_rate_error += hg
                * (c.reel_wrt_position.dot(&self.known_pos[b])
                    + c.reel_wrt_angle * reel_angle_error);
        }
        self.factor.solve(b, &mut self.residual);
        if reel {
            let r = &self.reel;
            let filtered = (reel_rate_error + r.row.dot(&self.residual[b]))
                / (1.0 - r.own - r.row.dot(&r.column[b]));
            for k in 0..=b {
                self.residual[k] += r.column[k] * filtered;
            }
            reel_angle_error += hg * filtered;
        }
        // the filtered errors: e′_x into known_pos, beside e′_v in residual
        let tolerance = scales.local_tolerance;
        let mut worst: Real = 0.0;
        for k in 0..=b {
            self.known_pos[k] += self.residual[k] * hg;
            let pos = self.known_pos[k];
            worst =
                worst.max(pos.norm() / (tolerance * scales.position.max(state.pos.get(k).norm())));
        }
        if scales.reel_angle > 0.0 {
            worst = worst.max(
                reel_angle_error.abs()
                    / (tolerance * scales.reel_angle.max(state.reel_angle.abs())),
            );
        }
        if scales.spin_rate > 0.0 {
            let spin: Real = (0..tableau.stages)
                .map(|j| h * tableau.error_weight(j) * self.stage_scalars[j].accel.spin_accel)
                .sum();
            worst =
                worst.max(spin.abs() / (tolerance * scales.spin_rate.max(state.spin_rate.abs())));
        }
        if let (ErrorNorm::ThreadAngularMomentum, Some(sc)) = (scales.norm, &model.spacecraft) {
            let (change, scale) = metrics::thread_angular_momentum_change(
                model,
                sc,
                state,
                (&self.known_pos, &self.residual),
                b + 1,
            );
            // at least the body's at the spin-rate scale: a scene whose
            // H is 0 (no spin) is not held to 0
            let floor = sc.inertia * scales.spin_rate;
            worst = worst.max(change.abs() / (tolerance * scale.max(floor)));
        }
        worst
    }

    /// After a failed step: the guesses of the step's start again (a failed
    /// iteration may have left them far off, or non-finite), for the retry.
    fn restore_guess(&mut self, start: Border) {
        self.acc.copy_from_slice(&self.start_acc);
        self.rates.spin_accel = start.spin_accel;
        self.rates.reel_accel = start.reel_accel;
    }

    /// Forms the stage `X, V, Ω` (and a reel's `φ`, `φ̇`) from the known
    /// part and the unknowns `A`, `Ω̇`, `φ̈`.
    fn form_stage(&mut self, hg: Real, known: &Known, border: Border) {
        self.form_nodes(hg, known, border, self.acc.len());
    }

    /// [`form_stage`](Self::form_stage) for nodes `0..nodes` only (the
    /// others keep what they had).
    fn form_nodes(&mut self, hg: Real, known: &Known, border: Border, nodes: usize) {
        let hg2 = hg * hg;
        for i in 0..nodes {
            let a = self.acc[i];
            self.stage.vel[i] = self.known_vel[i] + hg * a;
            self.stage.pos[i] = self.known_pos[i] + hg * self.known_vel[i] + hg2 * a;
        }
        self.stage.spin_rate = known.spin_rate + hg * border.spin_accel;
        self.stage.reel_rate = known.reel_rate + hg * border.reel_accel;
        self.stage.reel_angle = known.reel_angle + hg * known.reel_rate + hg2 * border.reel_accel;
    }

    /// Assembles and factors the iteration matrix at the current guess of a
    /// stage, formed in `stage` ([`form_stage`](Self::form_stage)) from `border`.
    fn factor<const SPINNING: bool>(&mut self, model: &Model, stage: &Stage, border: Border) {
        let (hg, descended) = (stage.hg, stage.descended);
        let spin_accel = border.spin_accel;
        let b = descended - 1;
        let bobbin = self.stage_bobbin(model, stage.t);
        let anchor = chain_jacobian(
            model,
            bobbin,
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
        if let Some(reel) = model.bobbin.law.reel() {
            let ends = BoundaryEnds::of(descended, &self.stage.pos, &self.stage.vel);
            let c = reel_coupling(model, reel, stage.t, descended, bobbin, &ends, hg);
            let column = &mut self.reel.column;
            column[..b].fill(Vec3::zeros());
            column[b] = (c.force_wrt_angle * hg + c.force_wrt_rate) * hg;
            self.factor.solve(b, column);
            self.reel.spin = (c.spin_wrt_angle * hg + c.spin_wrt_rate) * hg;
            self.reel.row = (c.reel_wrt_position * hg + c.reel_wrt_velocity) * hg;
            self.reel.own = (c.reel_wrt_angle * hg + c.reel_wrt_rate) * hg;
            self.reel.coupling = c;
        }
    }

    /// Each descended node's reach at the stage being solved, into `reach`:
    /// [`MAX_UPDATE_PER_LINK`] of its shortest link (the boundary link
    /// measured to its anchor, at least `ε`). (A dynamic reel's update
    /// moves the link's rest length, not its geometry: `Q` stays at the top
    /// of the turn.)
    fn link_reach(&mut self, model: &Model, t_stage: Real, b: usize) {
        let pos = &self.stage.pos;
        let (phi, phi_dot) = self.stage_bobbin(model, t_stage);
        let ends = BoundaryEnds::of(b + 1, pos, &self.stage.vel);
        let anchor = boundary_geometry(model, b + 1, phi, phi_dot, &ends)
            .map_or(Vec3::repeat(Real::INFINITY), |g| g.anchor);
        let mut previous_link = Real::INFINITY;
        for i in 0..=b {
            let next_link = if i < b {
                (pos[i + 1] - pos[i]).norm()
            } else {
                (anchor - pos[b]).norm().max(model.thread.epsilon)
            };
            self.reach[i] = MAX_UPDATE_PER_LINK * previous_link.min(next_link);
            previous_link = next_link;
        }
    }

    /// The factor (≤ 1) of the Newton update in `residual` that moves no
    /// descended node by more than its reach ([`link_reach`](Self::link_reach)).
    fn update_damping(&mut self, model: &Model, t_stage: Real, hg: Real, b: usize) -> Real {
        let hg2 = hg * hg;
        self.link_reach(model, t_stage, b);
        let mut damping: Real = 1.0;
        for i in 0..=b {
            let displacement = hg2 * self.residual[i].norm();
            if displacement > self.reach[i] {
                damping = damping.min(self.reach[i] / displacement);
            }
        }
        damping
    }

    /// Limits a stage's first guess of `A` (in `acc`) node by node: no
    /// descended node is put further than its reach from where `A = 0`
    /// would (the damping of Newton's updates, applied to the guess as an
    /// update from 0). A guess comes from the step before, and where that
    /// step was a sliver to an event it carries what the sliver resolved:
    /// on the Atwood reel of `tests/reel.rs` at a fixed 5 ms step, the 70 μs
    /// to the grid after a descent left the new boundary node at
    /// −6308 m/s² (its stiff link's vibration), which put it 1.4e-2 m off
    /// across a boundary link paid out for 70 μs; Newton's damped
    /// iteration went from there to a state from which the run failed at
    /// 0.354 s (the iteration not converging, the step halved 10 times).
    /// Limited, the run completes, at 2.15 iterations a stage (2.61 with
    /// the guess the node had on the bobbin).
    fn limit_guess(&mut self, model: &Model, stage: &Stage, border: Border) {
        let b = stage.descended - 1;
        let hg2 = stage.hg * stage.hg;
        self.residual[..=b].copy_from_slice(&self.acc[..=b]);
        self.acc[..=b].fill(Vec3::zeros());
        // the reach reads the descended nodes and the boundary link's far
        // end (node b + 1 at most): the nodes on the bobbin beyond it are
        // formed again with the stage's matrix
        let reached = (b + 2).min(self.acc.len());
        self.form_nodes(stage.hg, &stage.known, border, reached);
        self.link_reach(model, stage.t, b);
        for i in 0..=b {
            let guess = self.residual[i];
            let displacement = hg2 * guess.norm();
            self.acc[i] = if displacement > self.reach[i] {
                guess * (self.reach[i] / displacement)
            } else {
                guess
            };
        }
    }

    /// The updates of `Ω̇` and `φ̈` [rad/s²] of an iteration with a dynamic
    /// reel, from the chain's solve in `residual` (and in `spin_column`,
    /// when `SPINNING`, `K⁻¹` times `Ω̇`'s column), with `spin_residual` the
    /// iterate's `Ω̇` less the right-hand side's and `reel_residual` the
    /// right-hand side's `φ̈` less the iterate's; `residual` then holds the
    /// nodes' update. The Schur complement of the chain: with `ΔA = y +
    /// z_Ω·ΔΩ̇ + z_φ·Δφ̈`, `ΔΩ̇ − q_Ω·ΔA_b − (∂Ω̇/∂φ̈)·Δφ̈ = −spin_residual`
    /// and `Δφ̈ − q_φ·ΔA_b − (∂φ̈/∂φ̈)·Δφ̈ = φ̈_rhs − φ̈`.
    fn border_update<const SPINNING: bool>(
        &mut self,
        b: usize,
        spin_residual: Real,
        reel_residual: Real,
    ) -> (Real, Real) {
        let r = &self.reel;
        let y = self.residual[b];
        let (z_reel, q_reel) = (r.column[b], r.row);
        let (spin_update, reel_update) = if SPINNING {
            let (z_spin, q_spin) = (self.spin_column[b], self.torque_row);
            let a11 = 1.0 - q_spin.dot(&z_spin);
            let a12 = -(r.spin + q_spin.dot(&z_reel));
            let a21 = -q_reel.dot(&z_spin);
            let a22 = 1.0 - r.own - q_reel.dot(&z_reel);
            let r1 = q_spin.dot(&y) - spin_residual;
            let r2 = reel_residual + q_reel.dot(&y);
            let det = a11 * a22 - a12 * a21;
            ((r1 * a22 - a12 * r2) / det, (a11 * r2 - a21 * r1) / det)
        } else {
            let a22 = 1.0 - r.own - q_reel.dot(&z_reel);
            (0.0, (reel_residual + q_reel.dot(&y)) / a22)
        };
        for i in 0..=b {
            let mut delta = r.column[i] * reel_update;
            if SPINNING {
                delta += self.spin_column[i] * spin_update;
            }
            self.residual[i] += delta;
        }
        (spin_update, reel_update)
    }

    /// Newton's method on one stage, whose first iterate (`acc`, `border`)
    /// is formed in `stage` and factored; on return `acc` and `stage` hold
    /// the solution. Returns the stage's `Ω̇` and `φ̈`.
    fn solve_stage<const SPINNING: bool>(
        &mut self,
        model: &Model,
        stage: &Stage,
        mut border: Border,
    ) -> Result<Border, NewtonFailure> {
        let reel = model.bobbin.law.reel().is_some();
        let n = self.acc.len();
        let b = stage.descended - 1;
        let hg = stage.hg;
        let mut last_update = Real::NAN;
        let mut previous_update = Real::NAN;
        for iteration in 1..=self.settings.max_iterations {
            // A slowly contracting iteration (the geometry moved away from the
            // matrix's: a short or slack link, a kink) gets the matrix of the
            // current iterate: the full Newton method from there on.
            // (the first iterate was formed for the stage's factorisation)
            if iteration > 1 {
                self.form_stage(hg, &stage.known, border);
            }
            let contracting = last_update < REFACTOR_CONTRACTION * previous_update;
            if iteration > 2 && !contracting {
                self.factor::<SPINNING>(model, stage, border);
                self.stats.refactorisations += 1;
            }
            previous_update = last_update;
            self.rhs.evaluate::<SPINNING>(
                model,
                stage.t,
                stage.descended,
                &self.stage.pos,
                &self.stage.vel,
                self.stage.spin_rate,
                (self.stage.reel_angle, self.stage.reel_rate),
                &mut self.rates,
            );
            // Nodes on the bobbin: a(t) does not depend on the state (under
            // a prescribed law), so one update is exact. On a dynamic reel
            // they follow its φ̈ and act on nothing, so they do not count
            // for convergence: the right-hand side's φ̈ carries the stiff
            // link's round-off (its stretch, 1e-10 m at c = 1e7, is the
            // difference of two lengths of 0.3 m: 1.7e-6 of φ̈ measured),
            // which the bordered solve divides by the link's stiffness for
            // the reel but the nodes would take raw (they held the iteration
            // at 2.4e-13 m against a tolerance of 5e-14 m).
            let mut update = 0.0f64;
            for i in stage.descended..n {
                if !reel {
                    update = update.max((self.rates.acc[i] - self.acc[i]).amax());
                }
                self.acc[i] = self.rates.acc[i];
            }
            // The chain, rows scaled by m_i: right-hand side m·(a − A).
            for i in 0..=b {
                self.residual[i] = (self.rates.acc[i] - self.acc[i]) * model.mass[i];
            }
            let spin_residual = border.spin_accel - self.rates.spin_accel;
            if SPINNING {
                let sc = model
                    .spacecraft
                    .as_ref()
                    .expect("SPINNING requires a spacecraft");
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
            } else {
                self.factor.solve(b, &mut self.residual);
            }
            let (spin_update, reel_update) = if reel {
                let reel_residual = self.rates.reel_accel - border.reel_accel;
                self.border_update::<SPINNING>(b, spin_residual, reel_residual)
            } else if SPINNING {
                let q = &self.torque_row;
                let spin_update = (q.dot(&self.residual[b]) - spin_residual)
                    / (1.0 - q.dot(&self.spin_column[b]));
                for i in 0..=b {
                    self.residual[i] += self.spin_column[i] * spin_update;
                }
                (spin_update, 0.0)
            } else {
                (0.0, 0.0)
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
            if reel {
                // the paid-out length's change, R·(hγ)²·Δφ̈, as a node's move
                let radius = model.winding.radius(self.stage.reel_angle);
                update = update.max(radius * reel_update.abs());
            }
            border.spin_accel += spin_update * damping;
            border.reel_accel += reel_update * damping;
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
                self.form_stage(hg, &stage.known, border);
                return Ok(border);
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
/// layout of the chain's 3×3 blocks), and a dynamic reel's angle and rate.
#[derive(Debug, Clone)]
struct StageState {
    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    spin_rate: Real,
    reel_angle: Real,
    reel_rate: Real,
}

/// The scalar unknowns bordering the chain's: the body's `Ω̇` and a dynamic
/// reel's `φ̈` [rad/s²] (each 0 where there is none).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Border {
    spin_accel: Real,
    reel_accel: Real,
}

/// A solved stage's body and reel: rates [rad/s] and accelerations.
#[derive(Debug, Clone, Copy, Default)]
struct StageScalars {
    spin_rate: Real,
    reel_rate: Real,
    accel: Border,
}

/// The known part of a stage's body and reel: spin rate [rad/s], reel
/// angle [rad] and rate [rad/s].
#[derive(Debug, Clone, Copy)]
struct Known {
    spin_rate: Real,
    reel_angle: Real,
    reel_rate: Real,
}

/// A dynamic reel's border of a stage's iteration matrix, from the last
/// factorisation: with `A_b` the boundary node's unknown and `φ̈` the reel's
/// (which move positions by `(hγ)²` and velocities by `hγ` times themselves).
#[derive(Debug, Clone)]
struct ReelBorder {
    /// The boundary link's derivatives by the reel and node.
    coupling: ReelCoupling,
    /// `K⁻¹·g`: `g` the chain's column of `φ̈` (nonzero at the boundary
    /// node: `∂F/∂φ̈`), `K` the chain's matrix.
    column: Vec<Vec3>,
    /// `∂Ω̇/∂φ̈`.
    spin: Real,
    /// `∂φ̈/∂A_b` (the reel's row).
    row: Vec3,
    /// `∂φ̈/∂φ̈` through the stage's `φ` and `φ̇`.
    own: Real,
}

/// One stage's fixed data.
#[derive(Debug, Clone, Copy)]
struct Stage {
    /// Stage time [s].
    t: Real,
    /// `hγ` [s].
    hg: Real,
    descended: usize,
    /// Known part of the stage's body and reel.
    known: Known,
    /// 1-based.
    number: u32,
}
