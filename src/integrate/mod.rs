//! The methods that step the whole state (MODEL.md §7): the paper's classic
//! RK4 and two stiff-capable SDIRKs, with the groups frozen during a step; how
//! descent events are timed and the nodes on the bobbin moved; and the step
//! control the runner asks for the next step.

mod border;
mod chain_solve;
mod dirk;
mod rk4;
mod scales;
pub mod tableau;

pub use dirk::{Dirk, NewtonFailure, NewtonSettings, NewtonStats};
pub use rk4::Rk4;
pub use scales::{ErrorScales, LOCAL_ERROR_DIVISOR};
use tableau::Tableau;

use crate::math::Real;
use crate::model::Model;
use crate::model::state::State;
use crate::names::named_enum;

named_enum! {
    /// The integration methods, by their scenario names (`integrator.method`).
    pub enum MethodKind {
        /// Classic RK4, explicit; stable while `h` is under the chain's bound (∝ 1/√c).
        Rk4 = "rk4",
        /// Two-stage L-stable SDIRK of order 2 with Newton's method on the
        /// block-tridiagonal chain; no stability bound on `h`.
        Sdirk2 = "sdirk2",
        /// Alexander's three-stage L-stable SDIRK of order 3, solved like `sdirk2`.
        Sdirk3 = "sdirk3",
    }
}

/// What a method is, stated by the method (not inferred from its parts).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MethodProperties {
    /// It solves its stages by Newton's method, an iteration with its own
    /// settings (`integrator.newton_*`) that can fail.
    pub implicit: bool,
    /// The order `k` of its embedded local error estimate, `O(h^k)`, where
    /// it has one: only such a method chooses its own steps
    /// (`integrator.tolerance`).
    pub error_order: Option<u32>,
    /// Its step is bound by the chain's explicit stability limit (∝ 1/√c,
    /// [`crate::model::stability::StabilityBounds`]).
    pub stability_bound: bool,
    /// Its order of convergence.
    pub order: u32,
    /// Its stages a step: right-hand sides for an explicit method, Newton
    /// solves for an implicit one.
    pub stages: u32,
}

impl MethodKind {
    /// What the method is.
    pub const fn properties(self) -> MethodProperties {
        match self {
            MethodKind::Rk4 => MethodProperties {
                implicit: false,
                error_order: None,
                stability_bound: true,
                order: 4,
                stages: 4,
            },
            MethodKind::Sdirk2 => tableau::SDIRK2.properties(),
            MethodKind::Sdirk3 => tableau::SDIRK3.properties(),
        }
    }

    /// The tableau of an implicit method.
    fn tableau(self) -> Option<&'static Tableau> {
        match self {
            MethodKind::Rk4 => None,
            MethodKind::Sdirk2 => Some(&tableau::SDIRK2),
            MethodKind::Sdirk3 => Some(&tableau::SDIRK3),
        }
    }

    /// Whether the method solves its stages by Newton's method.
    pub const fn is_implicit(self) -> bool {
        self.properties().implicit
    }

    /// The order `k` of the method's local error estimate `O(h^k)`, where
    /// it has one.
    pub const fn error_order(self) -> Option<u32> {
        self.properties().error_order
    }

    /// The method's order of convergence.
    pub const fn order(self) -> u32 {
        self.properties().order
    }
}

/// The integration method of a run, with its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    Rk4,
    /// An SDIRK method (`kind` has a tableau) with its Newton settings.
    Implicit {
        kind: MethodKind,
        newton: NewtonSettings,
    },
}

impl Method {
    /// Which method this is.
    pub fn kind(&self) -> MethodKind {
        match self {
            Method::Rk4 => MethodKind::Rk4,
            Method::Implicit { kind, .. } => *kind,
        }
    }
}

named_enum! {
    /// When the groups are re-decided (MODEL.md §7).
    pub enum DescentEvents {
        /// At the end of each step (the reference).
        EndOfStep = "end_of_step",
        /// A step is split at each node's descent time `φ(t*) = (i − 1)·Δφ`.
        Exact = "exact",
    }
}

named_enum! {
    /// What an adaptive step's local error estimate holds to the local
    /// tolerance (a hundredth of `integrator.tolerance`).
    pub enum ErrorNorm {
        /// Each descended node's position and the spin rate (the default).
        Positions = "positions",
        /// Those, and the blades' angular momentum about the spin axis
        /// ([`crate::model::metrics::thread_angular_momentum_change`]):
        /// their velocity errors across the blade, weighted by mass and
        /// distance from the axis, which the positions do not bound where
        /// a heavy tip carries the angular momentum.
        ThreadAngularMomentum = "thread_angular_momentum",
    }
}

named_enum! {
    /// How the nodes on the bobbin move (MODEL.md §5, (2)).
    pub enum BobbinNodes {
        /// Their accelerations (2) are integrated like any others (MODEL.md as
        /// written). The method's error on the circle then accumulates until the
        /// node leaves: negligible with RK4, a phase lag of O(h²) over the run with
        /// a second-order method, which the stiff boundary link turns into a kick
        /// at the descent.
        Integrated = "integrated",
        /// Integrated, then set to the law's position and velocity (2) at the end
        /// of every step: exact while `φ(t)` is prescribed; on a dynamic reel,
        /// set from the reel's own `φ`, `φ̇` (the wound thread turns with it).
        /// The default of the implicit methods: an L-stable method damps a
        /// node's circular motion (sdirk2 drew a wound node 2e-5 m inside
        /// its 1 cm turn by the first descent of `spin-deploy-brake.toml`),
        /// which the stiff link then turns into a kick.
        Law = "law",
    }
}

/// How a run integrates: the method, how descent events are timed, and how
/// the nodes on the bobbin move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepping {
    pub method: Method,
    pub descent_events: DescentEvents,
    pub bobbin_nodes: BobbinNodes,
}

impl Stepping {
    /// The paper's reference: RK4, groups decided at the end of each step,
    /// the nodes on the bobbin integrated.
    pub const REFERENCE: Stepping = Stepping {
        method: Method::Rk4,
        descent_events: DescentEvents::EndOfStep,
        bobbin_nodes: BobbinNodes::Integrated,
    };
}

/// Why a method's step failed: only an implicit method's can.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepFailure {
    /// A stage's Newton iteration did not converge.
    Newton(NewtonFailure),
}

/// A method's workspace.
#[derive(Debug, Clone)]
pub enum Stepper {
    Rk4(Box<Rk4>),
    Implicit(Box<Dirk>),
}

impl Stepper {
    /// The workspace of `method` for states shaped like `like`.
    pub fn new(method: &Method, like: &State) -> Stepper {
        match method {
            Method::Rk4 => Stepper::Rk4(Box::new(Rk4::new(like))),
            Method::Implicit { kind, newton } => Stepper::Implicit(Box::new(Dirk::new(
                kind.tableau().expect("an implicit method has a tableau"),
                like,
                *newton,
            ))),
        }
    }

    /// Carries the global error of the states it steps, where its method
    /// can (an implicit one); whether it does.
    pub fn carry_error(&mut self) -> bool {
        match self {
            Stepper::Rk4(_) => false,
            Stepper::Implicit(dirk) => {
                dirk.carry_error();
                true
            }
        }
    }

    /// Advances `state` from `t` to `t + h` [s] with `descended` nodes off the
    /// bobbin. Only an implicit method can fail ([`StepFailure`]).
    #[inline]
    pub fn step(
        &mut self,
        model: &Model,
        t: Real,
        h: Real,
        descended: usize,
        state: &mut State,
    ) -> Result<(), StepFailure> {
        match (self, model.spacecraft.is_some()) {
            (Stepper::Rk4(s), true) => {
                s.step::<true>(model, t, h, descended, state);
                Ok(())
            }
            (Stepper::Rk4(s), false) => {
                s.step::<false>(model, t, h, descended, state);
                Ok(())
            }
            (Stepper::Implicit(s), true) => s.step::<true>(model, t, h, descended, state),
            (Stepper::Implicit(s), false) => s.step::<false>(model, t, h, descended, state),
        }
        .map_err(StepFailure::Newton)
    }

    /// Nodes `left` (0-based) left the bobbin where the last step ended: an
    /// implicit method's first guess of them is set again
    /// ([`Dirk::nodes_left`]); RK4 keeps nothing across steps.
    pub fn nodes_left(&mut self, left: std::ops::Range<usize>) {
        if let Stepper::Implicit(s) = self {
            s.nodes_left(left);
        }
    }

    /// The Newton counts, for an implicit method.
    pub fn newton_stats(&self) -> Option<NewtonStats> {
        match self {
            Stepper::Rk4(_) => None,
            Stepper::Implicit(s) => Some(s.stats()),
        }
    }

    /// The local error of the last step in the norm of `scales` (1 = at
    /// the local tolerance), for a method with an embedded pair; `state` is the step's result.
    pub fn local_error(
        &mut self,
        model: &Model,
        scales: &ErrorScales,
        state: &State,
    ) -> Option<Real> {
        match self {
            Stepper::Rk4(_) => None,
            Stepper::Implicit(s) => Some(s.local_error(model, scales, state)),
        }
    }
}

/// What the runner asks of a step control: where the next step should end,
/// and whether the step it took is kept. The runner cuts every step at the
/// next sample time and at the end of the run, so a control need not know
/// either; a rejected step is taken again from the same state.
pub trait StepControl {
    /// The time [s] the next step from `t` should reach (beyond `t`).
    fn propose(&mut self, t: Real) -> Real;
    /// The step from `t` to `t_next` [s] was integrated; `error` is the
    /// method's local error estimate, where it has one (1 = at the local
    /// tolerance).
    /// Whether the step is kept.
    fn accept(&mut self, t: Real, t_next: Real, error: Option<Real>) -> bool;
    /// Whether [`accept`](Self::accept) can ever refuse (the runner then
    /// keeps a copy of the state before each step, and a step whose
    /// implicit iteration failed is handed to
    /// [`newton_failed`](Self::newton_failed) instead of being halved).
    fn may_reject(&self) -> bool;
    /// The implicit iteration of the step from `t` to `t_next` [s] failed:
    /// whether to try again (with a step [`propose`](Self::propose) shortens).
    fn newton_failed(&mut self, _t: Real, _t_next: Real) -> bool {
        false
    }
    /// Nodes left the bobbin where the last step ended: a control that learns
    /// the step from the error starts over.
    fn restart(&mut self) {}
    /// After a rejection: the step [s] the control would try next, when it
    /// is too short to go on with (the tolerance cannot be met), else `None`.
    fn exhausted(&self) -> Option<Real> {
        None
    }
}

/// Steps chosen from the method's local error estimate: Gustafsson's PI
/// controller (Hairer & Wanner II, IV.8, (8.20); Söderlind 2002) with
/// `h_new = h·0.9·e^(−0.7/k)·e_prev^(0.4/k)` for a local error `O(h^k)`, the
/// change limited to [0.2, 5] (no growth right after a rejection); a step
/// with `e > 1` is rejected and retried at `h·max(0.2, 0.9·e^(−1/k))`; a
/// failed Newton iteration retries a quarter of the step. A step cut short
/// by the runner (a sample, the end) leaves the proposal as it was. A
/// descent starts the control over from its initial step: the equations
/// change there (a node joins the free thread by a boundary link of zero
/// length), and the error of the steps before says nothing of the steps
/// after (the codes restart their step selection at a discontinuity).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveSteps {
    /// The step [s] the next proposal takes.
    step: Real,
    /// The step [s] the control starts with, and starts over with.
    initial_step: Real,
    /// The end [s] of the last proposal.
    proposed: Real,
    /// `1/k`.
    exponent: Real,
    /// The last accepted step's error (1 before the first).
    previous_error: Real,
    rejected_last: bool,
    max_step: Real,
    /// Below this step [s] a failing run is given up.
    min_step: Real,
}

/// The controller's safety factor.
const SAFETY: Real = 0.9;
/// The most a step may shrink or grow in one change.
const MIN_FACTOR: Real = 0.2;
const MAX_FACTOR: Real = 5.0;
/// An error estimate below this counts as this (a zero would ask for an infinite step).
const MIN_ERROR: Real = 1e-10;

impl AdaptiveSteps {
    /// A controller for a local error `O(h^error_order)`, starting with
    /// `initial_step` [s], never above `max_step` [s]; a run of `span` [s]
    /// gives up below `1e−12·span`.
    pub fn new(error_order: u32, initial_step: Real, max_step: Real, span: Real) -> AdaptiveSteps {
        AdaptiveSteps {
            step: initial_step.min(max_step),
            initial_step: initial_step.min(max_step),
            proposed: Real::NEG_INFINITY,
            exponent: 1.0 / Real::from(error_order),
            previous_error: 1.0,
            rejected_last: false,
            max_step,
            min_step: 1e-12 * span,
        }
    }
}

impl StepControl for AdaptiveSteps {
    fn propose(&mut self, t: Real) -> Real {
        self.proposed = t + self.step;
        self.proposed
    }

    fn accept(&mut self, t: Real, t_next: Real, error: Option<Real>) -> bool {
        let taken = t_next - t;
        let e = error.unwrap_or(0.0);
        // (a NaN estimate is no acceptance: the step is cut the most)
        if e > 1.0 || e.is_nan() {
            let factor = SAFETY * e.powf(-self.exponent);
            self.step = taken
                * if factor.is_nan() {
                    MIN_FACTOR
                } else {
                    factor.max(MIN_FACTOR)
                };
            self.rejected_last = true;
            return false;
        }
        let e = e.max(MIN_ERROR);
        let mut factor =
            SAFETY * e.powf(-0.7 * self.exponent) * self.previous_error.powf(0.4 * self.exponent);
        factor = factor.clamp(MIN_FACTOR, MAX_FACTOR);
        if self.rejected_last {
            factor = factor.min(1.0);
        }
        let cut = t_next < self.proposed;
        let next = (taken * factor).min(self.max_step);
        self.step = if cut { next.max(self.step) } else { next };
        self.previous_error = e;
        self.rejected_last = false;
        true
    }

    fn may_reject(&self) -> bool {
        true
    }

    fn newton_failed(&mut self, t: Real, t_next: Real) -> bool {
        self.step = 0.25 * (t_next - t);
        self.rejected_last = true;
        self.step >= self.min_step
    }

    fn restart(&mut self) {
        self.step = self.step.min(self.initial_step);
        self.previous_error = 1.0;
        self.rejected_last = false;
    }

    fn exhausted(&self) -> Option<Real> {
        (self.step < self.min_step).then_some(self.step)
    }
}

/// A fixed step `h`: steps end on `t_start + k·h` (computed from `k`, not
/// accumulated), the last shortened to land on `end`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedSteps {
    t_start: Real,
    step: Real,
    end: Real,
    total: u64,
    taken: u64,
}

impl FixedSteps {
    /// Steps of `step` [s] from `t_start` to `end` [s].
    pub fn new(t_start: Real, step: Real, end: Real) -> FixedSteps {
        FixedSteps {
            t_start,
            step,
            end,
            total: steps_to(end - t_start, step),
            taken: 0,
        }
    }

    /// The number of steps from `t_start` to `end`.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// The end [s] of step `k` (1-based) of the grid.
    pub fn time_of_step(&self, k: u64) -> Real {
        if k >= self.total {
            self.end
        } else {
            self.t_start + k as Real * self.step
        }
    }

    /// The time `span` [s] after the start: the end once past it, and a step
    /// time where it is one but for round-off (within `1e−9·step`, so that
    /// a time between steps never cuts one to a sliver).
    pub fn time_after(&self, span: Real) -> Real {
        let t = self.t_start + span;
        if t >= self.end {
            return self.end;
        }
        let on_step = self.time_of_step((span / self.step).round() as u64);
        if (on_step - t).abs() <= 1e-9 * self.step {
            on_step
        } else {
            t
        }
    }
}

impl StepControl for FixedSteps {
    fn propose(&mut self, _t: Real) -> Real {
        self.time_of_step(self.taken + 1)
    }

    fn accept(&mut self, _t: Real, t_next: Real, _error: Option<Real>) -> bool {
        if t_next >= self.time_of_step(self.taken + 1) {
            self.taken += 1;
        }
        true
    }

    fn may_reject(&self) -> bool {
        false
    }
}

/// Number of steps of size `h` to reach `end`, the last shortened to land on it;
/// a remainder below `1e−9·h` is dropped.
pub fn steps_to(end: Real, h: Real) -> u64 {
    let whole = (end / h).floor();
    let rest = end - whole * h;
    whole as u64 + u64::from(rest > 1e-9 * h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_controller_follows_the_error_and_gives_up_below_its_minimum() {
        // a local error O(h^3): at e = 8 the step halves (0.9·8^(−1/3) = 0.45)
        let mut control = AdaptiveSteps::new(3, 0.1, 1.0, 10.0);
        let t_next = control.propose(0.0);
        assert_eq!(t_next, 0.1);
        assert!(!control.accept(0.0, t_next, Some(8.0)));
        assert!((control.propose(0.0) - 0.045).abs() < 1e-12);
        // accepted at a small error: no growth right after a rejection, then
        // the PI factor 0.9·e^(−0.7/3)·e_prev^(0.4/3) (3.6 at 1e-6 twice)
        assert!(control.accept(0.0, 0.045, Some(1e-6)));
        assert!((control.propose(0.045) - 0.09).abs() < 1e-12);
        assert!(control.accept(0.045, 0.09, Some(1e-6)));
        let grown = 0.045 * 0.9 * (1e-6 as Real).powf(-0.7 / 3.0) * (1e-6 as Real).powf(0.4 / 3.0);
        assert!((control.propose(0.09) - (0.09 + grown)).abs() < 1e-12);
        // at most fivefold: after an estimate of 1e-10 at the floor
        assert!(control.accept(0.09, 0.09 + grown, Some(0.0)));
        let t = 0.09 + grown;
        assert!((control.propose(t) - (t + 5.0 * grown)).abs() < 1e-12);
        // a non-finite estimate is a rejection, by the largest cut
        assert!(!control.accept(t, t + 5.0 * grown, Some(Real::NAN)));
        let t0 = t;
        assert!((control.propose(t0) - (t0 + grown)).abs() < 1e-12);
        assert_eq!(control.exhausted(), None);
        // rejected again and again, it gives up below 1e-12 of the run
        let mut t_next = control.propose(t0);
        while control.exhausted().is_none() {
            assert!(!control.accept(t0, t_next, Some(Real::INFINITY)));
            t_next = control.propose(t0);
        }
        assert!(control.exhausted().unwrap() < 1e-11);
    }

    #[test]
    fn last_step_lands_on_the_end() {
        assert_eq!(steps_to(1.0, 0.25), 4);
        assert_eq!(steps_to(1.0, 0.3), 4);
        assert_eq!(steps_to(0.1, 0.1), 1);
        let mut fixed = FixedSteps::new(0.5, 0.3, 1.5);
        let mut t = 0.5;
        let mut ends = Vec::new();
        while t < 1.5 {
            let next = fixed.propose(t);
            assert!(fixed.accept(t, next, None));
            ends.push(next);
            t = next;
        }
        assert_eq!(ends, [0.5 + 0.3, 0.5 + 2.0 * 0.3, 0.5 + 3.0 * 0.3, 1.5]);
    }
}
