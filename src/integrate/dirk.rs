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
//! derivatives by the reel's angle and rate
//! ([`reel_coupling`](crate::model::dynamics::reel_coupling)), and the two
//! scalar unknowns are found from a 2×2 Schur complement, so that the stiff
//! vibration of the reel against the link is as implicit as the chain's.
//! The border's rows and columns are [`ScalarBorder`]'s: this method sees
//! the scalar unknowns as an array and the state's scalars as [`Scalars`].
//!
//! L-stability damps the axial vibration of a stiff chain (the link stretch
//! follows its quasi-static value) instead of resolving it: the step is then
//! bounded by accuracy of the slow transverse motion, not by `√c`.

use crate::integrate::ErrorScales;
use crate::integrate::border::{ScalarBorder, Unknowns};
use crate::integrate::chain_solve::ChainFactor;
use crate::integrate::tableau::{MAX_STAGES, Tableau};
use crate::math::{Mat3, Real, Vec3};
use crate::model::Model;
use crate::model::dynamics::{VectorRhs, chain_jacobian};
use crate::model::energy::{self, Work};
use crate::model::links::{BoundaryEnds, LinkJacobian, boundary_geometry};
use crate::model::state::{Components, Quadrature, Rates, Scalars, State};

mod transport;

/// An iteration whose update shrinks by less than this factor refactors its matrix.
const REFACTOR_CONTRACTION: Real = 0.1;

/// A stage whose first update moved a node by more than this many times
/// the tolerance is refactored at its first iterate. A stiff link's axial
/// stiffness `c` leaks into its transverse direction by `c·δθ` where the
/// matrix's direction is `δθ` off, against a transverse stiffness of `T/ℓ +
/// m/(hγ)²`: on the paper's heliogyro (n = 20, c = 1e7 N/m) a guess
/// 3.4e-6 m off (2.7e-5 rad on a 0.125 m link, 270 N/m against about 3)
/// left a matrix that contracted by only 0.2–0.25 an iteration after the
/// first, while a matrix at the first iterate (6e-9 m off) converges in
/// one more. Measured on the paper's heliogyro at n = 1000 (iterations
/// a stage): 4.48 at 1e2 and at 1e4, 5.04 at 1e6, 6.69 at 1e8, 6.74
/// without. Not lower: at a fixed step of 10 ms (n = 100), whose first
/// updates are 1e4 to 1e6 times the tolerance and whose guess's matrix
/// contracts well (2.6 iterations a stage), 1e4 refactored 7 times as
/// often (18 807 against 2 561) to save 0.14 iterations a stage, 13 % more
/// time; 1e6 refactors 2 204 times, 2 % less time.
const REFACTOR_FIRST_UPDATE: Real = 1e6;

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
    /// Each solved stage's velocities and accelerations (`K_j`), and the
    /// rates of its scalars ([`Scalars::rates`]).
    stage_vel: Vec<Vec<Vec3>>,
    stage_acc: Vec<Vec<Vec3>>,
    stage_rates: [Scalars; MAX_STAGES],
    /// The last step's size [s] and descended nodes, for its error estimate.
    last_step: Real,
    last_descended: usize,
    rates: Rates,
    rhs: VectorRhs,
    links: Vec<LinkJacobian>,
    factor: ChainFactor,
    /// The right-hand side and solution of an iteration's solve.
    residual: Vec<Vec3>,
    /// The scalar unknowns' border of the iteration matrix.
    border: ScalarBorder,
    stats: NewtonStats,
    /// Each descended node's reach [m]: [`MAX_UPDATE_PER_LINK`] of its
    /// shortest link.
    reach: Vec<Real>,
    /// Each descended node's link's stretch at the step's start [m] (to
    /// the next node; the boundary node's to its anchor): the tension the
    /// iteration matrix's transverse stiffness is taken at
    /// ([`reference_stretch`](Self::reference_stretch)); `None` for a link
    /// that changed at a descent.
    stretch: Vec<Option<Real>>,
    /// The stage state component by component for the energy account's
    /// power (with the forces' scratch).
    energy_buffers: [Components; 3],
    /// The workspace of the global error carried beside the run, where the
    /// state carries it ([`State::error`]).
    transport: Option<Box<transport::Transport>>,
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
                scalars: Scalars::default(),
            },
            start_pos: zeros.clone(),
            start_vel: zeros.clone(),
            known_pos: zeros.clone(),
            known_vel: zeros.clone(),
            acc: zeros.clone(),
            start_acc: zeros.clone(),
            stage_vel: vec![zeros.clone(); tableau.stages],
            stage_acc: vec![zeros.clone(); tableau.stages],
            stage_rates: [Scalars::default(); MAX_STAGES],
            last_step: 0.0,
            last_descended: 0,
            rates: Rates::new(n),
            rhs: VectorRhs::new(n),
            links: vec![LinkJacobian::ZERO; n],
            factor: ChainFactor::new(n),
            residual: zeros,
            border: ScalarBorder::new(n),
            stats: NewtonStats::default(),
            reach: vec![0.0; n],
            stretch: vec![None; n],
            energy_buffers: std::array::from_fn(|_| Components::zeros(n)),
            transport: None,
        }
    }

    /// Carries the global error of the states it steps, each state's
    /// [`State::error`] (which the states stepped must then have).
    pub fn carry_error(&mut self) {
        let (nodes, stages) = (self.acc.len(), self.tableau.stages);
        self.transport
            .get_or_insert_with(|| Box::new(transport::Transport::new(nodes, stages)));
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
        let start_guess = self.rates.scalar_accelerations();
        let start_scalars = state.scalars();
        self.reference_stretch(model, t, descended, &start_scalars);
        if let (Some(transport), Some(error)) = (&mut self.transport, &state.error) {
            transport.begin(error, descended - 1);
        }
        for i in 0..tableau.stages {
            // The known part: y_n + h·Σ_j a_ij·K_j.
            let mut known = start_scalars;
            if i == 0 {
                self.known_pos.copy_from_slice(&self.start_pos);
                self.known_vel.copy_from_slice(&self.start_vel);
            } else {
                let start = (&self.start_pos[..], &self.start_vel[..]);
                let stages = (&self.stage_vel[..], &self.stage_acc[..]);
                for k in 0..n {
                    (self.known_pos[k], self.known_vel[k]) =
                        known_part(tableau, (i, h), start, stages, k);
                }
                for j in 0..i {
                    known = known.add(h * tableau.a[i][j], &self.stage_rates[j]);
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
            let unknowns = self
                .solve_stage::<SPINNING>(model, &stage, guess)
                .inspect_err(|_| self.restore_guess(start_guess))?;
            self.stage_vel[i].copy_from_slice(&self.stage.vel);
            self.stage_acc[i].copy_from_slice(&self.acc);
            self.carry_stage::<SPINNING>(model, &stage, (i, h), unknowns);
            let power = if model.energy_account {
                self.power(model, stage.t, descended)
            } else {
                Work::default()
            };
            let control = model.control_torque_at(stage.t, &self.stage.scalars);
            self.stage_rates[i] = self.stage.scalars.rates(unknowns, &power, control);
        }
        // Stiffly accurate: the new state is the last stage; the quadratures
        // (which enter no stage) by the weights, `h·Σ b_j·ẏ_j`.
        let last = tableau.stages - 1;
        state.pos.load(&self.stage.pos);
        state.vel.load(&self.stage.vel);
        let (mut increment, mut stage_by_stage) = (Scalars::default(), start_scalars);
        for j in 0..tableau.stages {
            let (weight, rate) = (h * tableau.weight(j), &self.stage_rates[j]);
            increment = increment.add(weight, rate);
            stage_by_stage = stage_by_stage.add(weight, rate);
        }
        let solved = &self.stage.scalars;
        state.set_scalars(&Scalars(std::array::from_fn(
            |k| match Scalars::QUADRATURE[k] {
                Some(Quadrature::Summed) => start_scalars.0[k] + increment.0[k],
                Some(Quadrature::StageByStage) => stage_by_stage.0[k],
                None => solved.0[k],
            },
        )));
        let end_accel = self.stage_rates[last].accelerations();
        if let Some(mut error) = state.error.take() {
            let accel = (start_guess, end_accel);
            let span = (t, h, descended);
            self.end_transport::<SPINNING>(model, span, &start_scalars, accel, state, &mut error);
            state.error = Some(error);
        }
        self.rates.set_scalar_accelerations(end_accel);
        self.last_step = h;
        self.last_descended = descended;
        Ok(())
    }

    /// Each descended node's link's stretch at the step's start, time `t`
    /// [s], with `descended` nodes off and the state's `scalars`, into
    /// `stretch` (the start in `start_pos`, `start_vel`). The iteration
    /// matrix's transverse stiffness of a link, `T/ℓ`, is taken at this
    /// tension rather than at the iterate's: a stiff link's tension
    /// `c·(ℓ − l0)` at a guess 1e-7 m off in its length is off by
    /// `c·1e-7 m` (1 N at c = 1e7 N/m), and over the short boundary link
    /// after a descent (microns to millimetres) that is a transverse
    /// stiffness off by orders of magnitude. On the paper's heliogyro at
    /// n = 1000 the iteration then cycled (an update 50 to 160 times the one
    /// before, then back) in about 6 100 of 14 063 stages (at a Newton
    /// tolerance of 1e-10), nearly all with the boundary link under 4 mm:
    /// at 1e-14, 5.01 iterations a stage and 26 621 refactorisations; at the
    /// start's tension, 3.93 and 16 760, for the same 6 882 steps and
    /// results (the lag, Ω_final and H drift to the digits printed). The
    /// axial stiffness `c` is exact either way.
    ///
    /// Just after a descent the links paid out since the last step (the new
    /// boundary link, from a zero rest length) have no start of their own:
    /// they take the tension of the link before them, the old boundary
    /// link (the thread's tension is continuous over a node; the new link's
    /// geometry at the start, zero length, gives no tension: with it the
    /// steps over a descent failed to converge, 2 225 times at 1e-10). At
    /// the iterate's tension instead, the first step after a descent took
    /// 5.7 iterations a stage (the second update 40 times the first, then
    /// full Newton from far); at the old link's, 2.1, and over the run 2.30
    /// iterations a stage instead of 2.90, 2 344 refactorisations instead of
    /// 9 046, for 6 883 steps instead of 6 887 (n = 1000, default tolerance).
    fn reference_stretch(&mut self, model: &Model, t: Real, descended: usize, scalars: &Scalars) {
        let b = descended - 1;
        let pos = &self.start_pos;
        for k in 0..b {
            self.stretch[k] = Some((pos[k + 1] - pos[k]).norm() - model.l0);
        }
        let (phi, phi_dot) = model.bobbin_of(t, scalars);
        let ends = BoundaryEnds::of(descended, pos, &self.start_vel);
        self.stretch[b] = boundary_geometry(model, descended, phi, phi_dot, &ends)
            .map(|g| (g.anchor - pos[b]).norm() - g.rest_length);
        let before = self.last_descended;
        if before > 0 && descended > before {
            // the links paid out since: at the tension of the link before them
            let kept = self.stretch[before - 1];
            self.stretch[before..=b].fill(kept);
        } else if before > 0 && descended != before {
            self.stretch[b] = None;
            if b > 0 {
                self.stretch[b - 1] = None;
            }
        }
    }

    /// The bobbin's angle and rate [rad, rad/s] at the stage being solved
    /// (time `t` [s]): a dynamic reel's stage values, or the law's.
    fn stage_bobbin(&self, model: &Model, t: Real) -> (Real, Real) {
        model.bobbin_of(t, &self.stage.scalars)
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
            &self.stage.scalars,
            scratch,
        )
    }

    /// The first guess of stage `i`'s `A` (into `acc`) and `Ω̇`, `φ̈`
    /// (returned): for the first stage, the last stage of the previous step
    /// (the acceleration at this state, to the tolerance); then extrapolated
    /// linearly in time through the last two known points, the step's start
    /// (`c = 0`, that same guess) and the stages solved.
    fn guess(&mut self, i: usize, start: Unknowns) -> Unknowns {
        let tableau = self.tableau;
        if i == 0 {
            return start;
        }
        // the earlier point: the start, or the stage before the last
        let (c0, a0, s0) = if i >= 2 {
            (
                tableau.c[i - 2],
                &self.stage_acc[i - 2],
                self.stage_rates[i - 2].accelerations(),
            )
        } else {
            (0.0, &self.start_acc, start)
        };
        let c1 = tableau.c[i - 1];
        let (a1, s1) = (
            &self.stage_acc[i - 1],
            self.stage_rates[i - 1].accelerations(),
        );
        let extrapolate = (tableau.c[i] - c0) / (c1 - c0);
        for ((acc, a0), a1) in self.acc.iter_mut().zip(a0).zip(a1) {
            *acc = a0 + (a1 - a0) * extrapolate;
        }
        std::array::from_fn(|k| s0[k] + (s1[k] - s0[k]) * extrapolate)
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
    /// With [`ErrorNorm::ThreadAngularMomentum`](crate::integrate::ErrorNorm::ThreadAngularMomentum) (and a spacecraft) the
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
        // the scalars' embedded difference, h·Σ (b_j − b̂_j)·ẏ_j
        let mut scalar_error = Scalars::default();
        for j in 0..tableau.stages {
            scalar_error = scalar_error.add(h * tableau.error_weight(j), &self.stage_rates[j]);
        }
        let filtered = self.border.filter_error(
            model,
            &scalar_error,
            &self.known_pos[b],
            &self.factor,
            &mut self.residual,
            (b, hg),
        );
        // the filtered errors: e′_x into known_pos, beside e′_v in residual
        let tolerance = scales.local_tolerance;
        let mut worst: Real = 0.0;
        for k in 0..=b {
            self.known_pos[k] += self.residual[k] * hg;
            let pos = self.known_pos[k];
            worst =
                worst.max(pos.norm() / (tolerance * scales.position.max(state.pos.get(k).norm())));
        }
        worst = worst.max(scales.scalar_error(&filtered, state));
        let errors = (&self.known_pos[..], &self.residual[..]);
        if let Some(error) = scales.angular_momentum_error(model, state, errors, b + 1) {
            worst = worst.max(error);
        }
        worst
    }

    /// After a failed step: the guesses of the step's start again (a failed
    /// iteration may have left them far off, or non-finite), for the retry.
    fn restore_guess(&mut self, start: Unknowns) {
        self.acc.copy_from_slice(&self.start_acc);
        self.rates.set_scalar_accelerations(start);
    }

    /// Forms the stage `X, V, Ω` (and a reel's `φ`, `φ̇`) from the known
    /// part and the unknowns `A`, `Ω̇`, `φ̈`.
    fn form_stage(&mut self, hg: Real, known: &Scalars, unknowns: Unknowns) {
        self.form_nodes(hg, known, unknowns, self.acc.len());
    }

    /// [`form_stage`](Self::form_stage) for nodes `0..nodes` only (the
    /// others keep what they had).
    fn form_nodes(&mut self, hg: Real, known: &Scalars, unknowns: Unknowns, nodes: usize) {
        let hg2 = hg * hg;
        for i in 0..nodes {
            let a = self.acc[i];
            self.stage.vel[i] = self.known_vel[i] + hg * a;
            self.stage.pos[i] = self.known_pos[i] + hg * self.known_vel[i] + hg2 * a;
        }
        self.stage.scalars = known.formed(hg, unknowns);
    }

    /// Assembles and factors the iteration matrix at the current guess of a
    /// stage, formed in `stage` ([`form_stage`](Self::form_stage)) from
    /// `unknowns`: the chain's blocks, then the scalar unknowns' border.
    fn factor<const SPINNING: bool>(&mut self, model: &Model, stage: &Stage, unknowns: Unknowns) {
        let (hg, descended) = (stage.hg, stage.descended);
        let b = descended - 1;
        let bobbin = self.stage_bobbin(model, stage.t);
        let anchor = chain_jacobian(
            model,
            bobbin,
            descended,
            &self.stage.pos,
            &self.stage.vel,
            &mut self.links,
            &self.stretch,
        );
        let hg2 = hg * hg;
        for (s, j) in self.factor.couplings_mut(b).iter_mut().zip(&self.links) {
            *s = j.wrt_position * hg2 + j.wrt_velocity * hg;
        }
        // ∂a/∂x and ∂a/∂v of the frame's terms (at the guessed unknowns),
        // and of the forces' isotropic damping: ∂F/∂v = −k·share·I.
        let inertial =
            ScalarBorder::pivot_term::<SPINNING>(model, &self.stage.scalars, unknowns, hg);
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
        let nodes = (&anchor, &self.stage.pos[..], &self.stage.vel[..]);
        let at = (stage.t, descended, bobbin, &self.stage.scalars);
        self.border
            .factor::<SPINNING>(model, at, nodes, &self.factor, hg);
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
    fn limit_guess(&mut self, model: &Model, stage: &Stage, unknowns: Unknowns) {
        let b = stage.descended - 1;
        let hg2 = stage.hg * stage.hg;
        self.residual[..=b].copy_from_slice(&self.acc[..=b]);
        self.acc[..=b].fill(Vec3::zeros());
        // the reach reads the descended nodes and the boundary link's far
        // end (node b + 1 at most): the nodes on the bobbin beyond it are
        // formed again with the stage's matrix
        let reached = (b + 2).min(self.acc.len());
        self.form_nodes(stage.hg, &stage.known, unknowns, reached);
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

    /// Newton's method on one stage, whose first iterate (`acc`, `unknowns`)
    /// is formed in `stage` and factored; on return `acc` and `stage` hold
    /// the solution. Returns the stage's scalar unknowns.
    fn solve_stage<const SPINNING: bool>(
        &mut self,
        model: &Model,
        stage: &Stage,
        mut unknowns: Unknowns,
    ) -> Result<Unknowns, NewtonFailure> {
        // (the nodes on the bobbin count for convergence under a prescribed law)
        let prescribed = model.bobbin.law.is_prescribed();
        let n = self.acc.len();
        let b = stage.descended - 1;
        let hg = stage.hg;
        let spin_rate_scale = ErrorScales::spin_rate_scale(model);
        let mut last_update = Real::NAN;
        let mut previous_update = Real::NAN;
        for iteration in 1..=self.settings.max_iterations {
            // A slowly contracting iteration (the geometry moved away from the
            // matrix's: a short or slack link, a kink), and a first update
            // far outside the tolerance ([`REFACTOR_FIRST_UPDATE`]), get the
            // matrix of the current iterate: the full Newton method from
            // there on. (The first iterate was formed for the stage's
            // factorisation; the later ones only up to the boundary link's
            // far end: the nodes on the bobbin beyond it are read by
            // nothing until the stage is solved.)
            if iteration > 1 {
                self.form_nodes(hg, &stage.known, unknowns, (b + 2).min(n));
            }
            let tolerance = self.settings.tolerance * model.thread.length;
            let contracting = last_update < REFACTOR_CONTRACTION * previous_update;
            let far = iteration == 2 && last_update > REFACTOR_FIRST_UPDATE * tolerance;
            if (iteration > 2 && !contracting) || far {
                self.factor::<SPINNING>(model, stage, unknowns);
                self.stats.refactorisations += 1;
            }
            previous_update = last_update;
            self.rhs.evaluate::<SPINNING>(
                model,
                stage.t,
                stage.descended,
                &self.stage.pos,
                &self.stage.vel,
                &self.stage.scalars,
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
                if prescribed {
                    update = update.max((self.rates.acc[i] - self.acc[i]).amax());
                }
                self.acc[i] = self.rates.acc[i];
            }
            // The chain, rows scaled by m_i: right-hand side m·(a − A).
            for i in 0..=b {
                self.residual[i] = (self.rates.acc[i] - self.acc[i]) * model.mass[i];
            }
            let stage_state = (
                &self.stage.pos[..],
                &self.stage.vel[..],
                &self.stage.scalars,
            );
            let updates = self.border.solve::<SPINNING>(
                model,
                stage_state,
                unknowns,
                &self.rates,
                &self.factor,
                &mut self.residual,
                b,
                hg,
            );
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
            // (a dynamic reel's paid-out length, R·(hγ)²·Δφ̈, and the spin
            // rate's change, as a node's move)
            update = update.max(ScalarBorder::update_reach(
                model,
                &self.stage.scalars,
                updates,
                (hg, spin_rate_scale),
            ));
            for (unknown, update) in unknowns.iter_mut().zip(updates) {
                *unknown += update * damping;
            }
            // Converged when the full Newton step (not the damped one: a
            // damped step is short because the iterate is far) moves no node
            // by more than the tolerance, and, after the first, when the
            // steps' contraction θ says what is left, θ/(1 − θ) of the last
            // (Hairer & Wanner II, IV.8), is within it too: a stagnating
            // iteration (θ near or over 1, e.g. on round-off) is not converged.
            // (Hairer & Wanner stop on θ/(1 − θ)·|Δ| alone, and on the first
            // iteration on the last stage's η^0.8: tried, it saved 1.0 to 2.2
            // iterations a stage, but on paper-stiffness at c = 1e9 the RMS
            // error of Δυ against RK4 went, with the first-update
            // refactorisation at 1e4, from 0.0059° to 0.0073° at tolerance
            // 1e-4, 0.0006° to 0.0015° at 1e-5 and 0.06° to 0.80° at 1e-2,
            // sdirk3's from 0.0054° to 0.0148° at 1e-4, also with η = 1 after
            // every refactorisation; without it 23° at 1e-2 and sdirk3's
            // 0.33° at 1e-4: an update under θ's estimate but over the
            // tolerance leaves the stiff links' tension off by c·δx.)
            last_update = hg * hg * update;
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
                self.form_stage(hg, &stage.known, unknowns);
                return Ok(unknowns);
            }
        }
        Err(NewtonFailure {
            stage: stage.number,
            iterations: self.settings.max_iterations,
            last_update,
        })
    }
}

/// Node `k`'s known part of stage `i` of a step of `h` [s], `x_n + h·Σ_j
/// a_ij·V_j` and `v_n + h·Σ_j a_ij·A_j` over the earlier stages, from the
/// step's start `(x_n, v_n)` and the stages' `(V_j, A_j)`, node by node.
#[inline(always)]
fn known_part(
    tableau: &Tableau,
    (i, h): (usize, Real),
    (pos, vel): (&[Vec3], &[Vec3]),
    (stage_vel, stage_acc): (&[Vec<Vec3>], &[Vec<Vec3>]),
    k: usize,
) -> (Vec3, Vec3) {
    let (mut pos, mut vel) = (pos[k], vel[k]);
    for j in 0..i {
        let w = h * tableau.a[i][j];
        pos += w * stage_vel[j][k];
        vel += w * stage_acc[j][k];
    }
    (pos, vel)
}

/// A stage's positions and velocities, one vector per node (the layout of
/// the chain's 3×3 blocks), and its scalars.
#[derive(Debug, Clone)]
struct StageState {
    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    scalars: Scalars,
}

/// One stage's fixed data.
#[derive(Debug, Clone, Copy)]
struct Stage {
    /// Stage time [s].
    t: Real,
    /// `hγ` [s].
    hg: Real,
    descended: usize,
    /// Known part of the stage's scalars.
    known: Scalars,
    /// 1-based.
    number: u32,
}
