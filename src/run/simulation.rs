//! The loop of one run (MODEL.md §6, §7): each step proposed, cut at the
//! events and samples, taken, judged, checked for the run's end, sampled,
//! and its events settled. The loop's components keep their own state: the
//! events (`run/events.rs`), the sampler (`run/sampler.rs`) and the ledgers
//! (`run/ledger.rs`).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::integrate::{
    BobbinNodes, DescentEvents, ErrorScales, StepControl, StepFailure, Stepper, Stepping,
};
use crate::math::Real;
use crate::model::Model;
use crate::model::energy::EnergyAccount;
use crate::model::state::{NonFinite, State, StateError};
use crate::run::clock::thread_cpu_time;
use crate::run::events::Events;
use crate::run::ledger::{AngularMomentum, Ledgers};
use crate::run::sampler::{Moment, Sampler};
use crate::run::{Diagnostics, Observer, Outcome, RunPlan, SampleClock, Termination};

/// How many times a failing implicit step is halved before the run fails.
pub const MAX_HALVINGS: u32 = 10;

/// One simulation: the model, its state and the stepper's workspace.
#[derive(Debug, Clone)]
pub struct Simulation<'m> {
    pub(super) model: &'m Model,
    pub(super) state: State,
    /// Time [s].
    pub(super) t: Real,
    /// Number of descended nodes `D`.
    pub(super) descended: usize,
    pub(super) stepper: Stepper,
    bobbin_nodes: BobbinNodes,
    pub(super) events: Events,
    pub(super) ledgers: Ledgers,
    pub(super) integration: Integration,
    /// The 0-based node whose `Δυ` is reported.
    metrics_node: usize,
    /// The Newton iterations after which the run gives up
    /// ([`Termination::OverBudget`]), if any.
    newton_budget: Option<u64>,
}

/// What the integrator steps of a run count and keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Integration {
    /// Integrator steps taken.
    steps: u64,
    /// Implicit steps whose iteration failed and were halved.
    halvings: u64,
    /// Whether a failing implicit step is retried as two halves (else the
    /// failure goes to the step control).
    halve_failures: bool,
    /// The scales of the local error estimate, for an adaptive plan.
    error_scales: Option<ErrorScales>,
    /// The largest local error of the integrator steps since the runner's
    /// step began (a step is split at descents).
    pub(super) step_error: Real,
}

/// Where a step is to end, and whether that end is a descent event.
#[derive(Debug, Clone, Copy)]
struct Proposal {
    /// The step's start [s].
    t0: Real,
    /// Its end [s].
    t_next: Real,
    at_event: bool,
}

/// A step taken: the proposal, its end moved to a dynamic reel's event where
/// it met one (`reel_event`), and the nodes that left within it (a fixed
/// plan settles the groups as it steps).
#[derive(Debug, Clone, Copy)]
struct Taken {
    proposal: Proposal,
    reel_event: bool,
    left: usize,
}

/// What the step control made of a step.
enum Verdict {
    /// Kept.
    Kept(Taken),
    /// Rejected, the simulation put back: the step is taken again.
    Retaken,
    /// The run ends.
    Ended(Termination),
}

/// What the loop counts.
#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    steps: u64,
    rejected_steps: u64,
    descents: usize,
}

impl<'m> Simulation<'m> {
    /// The simulation at `t = 0` with the initial conditions (17). `metrics_node`
    /// is the 0-based node whose `Δυ` is reported.
    pub fn new(model: &'m Model, stepping: Stepping, metrics_node: usize) -> Simulation<'m> {
        Simulation::from_state(model, stepping, 0.0, State::initial(model), metrics_node)
    }

    /// The simulation started from `state` at time `t` [s] (the groups follow
    /// from `φ(t)`; `H` is booked from this state; an error it carried is
    /// dropped: see [`carrying_error`](Self::carrying_error)).
    pub fn from_state(
        model: &'m Model,
        stepping: Stepping,
        t: Real,
        mut state: State,
        metrics_node: usize,
    ) -> Simulation<'m> {
        state.error = None;
        let descended = model.descended_at(model.bobbin_at(t, &state).0);
        Simulation {
            model,
            stepper: Stepper::new(&stepping.method, &state),
            bobbin_nodes: stepping.bobbin_nodes,
            events: Events::new(stepping.descent_events),
            ledgers: Ledgers::open(model, t, &state, descended),
            integration: Integration {
                steps: 0,
                halvings: 0,
                halve_failures: true,
                error_scales: None,
                step_error: 0.0,
            },
            state,
            t,
            descended,
            metrics_node,
            newton_budget: None,
        }
    }

    /// The simulation ending as [`Termination::OverBudget`] once its Newton
    /// iterations (rejected steps' too) pass `budget`.
    pub fn with_newton_budget(mut self, budget: Option<u64>) -> Simulation<'m> {
        self.newton_budget = budget;
        self
    }

    /// The simulation carrying its state's global error beside it
    /// ([`State::error`]), from none at its start, where its method can (an
    /// implicit one).
    pub fn carrying_error(self) -> Simulation<'m> {
        let nodes = self.state.nodes();
        self.carrying_error_from(StateError::zero(nodes))
    }

    /// [`carrying_error`](Self::carrying_error) from the error `start` at
    /// its start.
    pub fn carrying_error_from(mut self, start: StateError) -> Simulation<'m> {
        if self.stepper.carry_error() {
            self.state.error = Some(Box::new(start));
        }
        self
    }

    /// Time [s].
    pub fn time(&self) -> Real {
        self.t
    }

    /// The state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Number of descended nodes `D`.
    pub fn descended(&self) -> usize {
        self.descended
    }

    /// The bobbin angle `φ` [rad] and rate `φ̇` [rad/s] now.
    pub(super) fn bobbin(&self) -> (Real, Real) {
        self.model.bobbin_at(self.t, &self.state)
    }

    /// The moment the simulation is at, as the sampler reads it.
    fn moment(&self) -> Moment<'_> {
        Moment {
            model: self.model,
            t: self.t,
            state: &self.state,
            descended: self.descended,
            ledgers: &self.ledgers,
        }
    }

    /// The energy account now (`run.energy_account`).
    pub fn energy_account(&self) -> Option<EnergyAccount> {
        self.ledgers
            .energy_account(self.model, self.t, &self.state, self.descended)
    }

    /// The angular-momentum account now, with a spacecraft.
    pub fn angular_momentum(&self) -> Option<AngularMomentum> {
        self.ledgers
            .angular_momentum(self.model, &self.state, self.descended)
    }

    /// The diagnostics of the current state.
    pub fn diagnostics(&self) -> Diagnostics {
        self.moment().diagnostics(self.metrics_node)
    }

    /// Runs to `plan.end_time`, feeding `observers` with the samples; stops at
    /// the next step once `stop` is raised. The plan's step control chooses
    /// each step and may reject it (the step is then taken again from the
    /// same state); every step is cut at the next sample time, so that the
    /// samples land on the plan's sample times. A non-finite state ends the
    /// run at once as [`Termination::Diverged`]; the diverged state is not sampled.
    pub fn run(
        self,
        plan: &RunPlan,
        observers: &mut [&mut dyn Observer],
        stop: &AtomicBool,
    ) -> Outcome {
        let t_start = self.t;
        self.drive(
            &mut *plan.step_control(t_start),
            &plan.sample_clock(t_start),
            plan,
            observers,
            stop,
        )
    }

    /// [`run`](Self::run) with the step control and sample clock given: the
    /// loop, stage by stage.
    fn drive(
        mut self,
        control: &mut dyn StepControl,
        clock: &SampleClock,
        plan: &RunPlan,
        observers: &mut [&mut dyn Observer],
        stop: &AtomicBool,
    ) -> Outcome {
        let (started, cpu_started) = (Instant::now(), thread_cpu_time());
        let mut sampler = Sampler::new(
            self.model,
            plan,
            clock,
            self.t,
            self.bobbin_nodes,
            self.metrics_node,
        );
        self.integration.halve_failures = !control.may_reject();
        self.integration.error_scales = plan.error_scales();
        // the simulation before each step: for a control that may reject
        // it, and the interpolated samples' start
        let mut before = (control.may_reject() || sampler.interpolating()).then(|| self.snapshot());
        let mut tally = Tally::default();
        let mut end = sampler.start(&self.moment(), observers);
        while end.is_none() && self.t < plan.end_time {
            if stop.load(Ordering::Relaxed) {
                end = Some(Termination::Interrupted { t: self.t });
                break;
            }
            // propose the step's end, cut at the events and the samples
            let proposal = self.propose(control, plan, &sampler);
            if let Some(before) = &mut before {
                self.save(before);
            }
            // take the step (again to a dynamic reel's event within it)
            let taken = self.take(proposal, &sampler, before.as_ref());
            // judge it: kept, taken again, or the run's end
            let taken = match self.judge(proposal, taken, control, before.as_ref(), &mut tally) {
                Verdict::Kept(taken) => taken,
                Verdict::Retaken => continue,
                Verdict::Ended(termination) => {
                    end = Some(termination);
                    break;
                }
            };
            // terminate: the Newton budget, divergence, a reel turned back
            if let Some(termination) = self.terminated() {
                end = Some(termination);
                break;
            }
            // sample within the step, then settle its events
            if let (true, Some(start)) = (sampler.interpolating(), &before) {
                let at = self.moment();
                end = sampler.within_step(&start.state, proposal.t0, &at, tally.steps, observers);
            }
            tally.descents += self.settle(taken, control, &mut sampler);
            // sample at its end; a dynamic reel's full deployment ends the run
            let (t_next, steps) = (taken.proposal.t_next, tally.steps);
            end = end.or_else(|| sampler.at_step_end(t_next, &self.moment(), steps, observers));
            end = end.or_else(|| self.deployed(&mut sampler, steps, observers));
        }
        self.outcome(end, plan, tally, started.elapsed(), cpu_started)
    }

    /// Propose: the step's end, from the control's proposal cut at
    /// the run's end and, on a fixed plan, at the next sample time; on an
    /// adaptive plan (whose samples are interpolated) at a kink of the
    /// bobbin law and at an exact descent instead, so that the solution is
    /// smooth within the step.
    fn propose(
        &self,
        control: &mut dyn StepControl,
        plan: &RunPlan,
        sampler: &Sampler,
    ) -> Proposal {
        let t0 = self.t;
        let mut t_next = control.propose(t0).min(plan.end_time);
        let mut at_event = false;
        if sampler.interpolating() {
            if let Some(t_kink) = self.model.bobbin.law.next_breakpoint(t0) {
                t_next = t_next.min(t_kink);
            }
            if self.events.mode == DescentEvents::Exact
                && let Some(t_event) = self.next_descent_time()
                && t_event <= t_next
            {
                t_next = t_event;
                at_event = true;
            }
        } else {
            t_next = t_next.min(sampler.next_time());
        }
        Proposal {
            t0,
            t_next,
            at_event,
        }
    }

    /// Take: the step to the proposal's end (on a fixed plan with
    /// its descents settled as it goes, [`step_to`](Self::step_to)), then,
    /// where a dynamic reel reached an exact event within it, again to the
    /// event (from `before`'s state).
    fn take(
        &mut self,
        mut proposal: Proposal,
        sampler: &Sampler,
        before: Option<&Snapshot>,
    ) -> Result<Taken, StepFailure> {
        self.integration.step_error = 0.0;
        if !sampler.interpolating() {
            let left = self.step_to(proposal.t_next)?;
            return Ok(Taken {
                proposal,
                reel_event: false,
                left,
            });
        }
        self.integrate_to(proposal.t_next)?;
        let reel_event = before.and_then(|start| {
            let t_event = self.reel_event_time(&start.state, proposal.t0)?;
            Some((start, t_event))
        });
        if let Some((start, t_event)) = reel_event {
            proposal.at_event = self.descended < self.model.max_descended();
            proposal.t_next =
                self.integrate_to_reel_event(&start.state, proposal.t0, t_event, proposal.t_next)?;
        }
        Ok(Taken {
            proposal,
            reel_event: reel_event.is_some(),
            left: 0,
        })
    }

    /// Judge: the step control keeps the step or rejects it (the
    /// simulation is put back to `before`), or the run ends: the implicit
    /// iteration of the step `proposal` failed where the control does not
    /// retry, or the control gave up.
    fn judge(
        &mut self,
        proposal: Proposal,
        taken: Result<Taken, StepFailure>,
        control: &mut dyn StepControl,
        before: Option<&Snapshot>,
        tally: &mut Tally,
    ) -> Verdict {
        let taken = match taken {
            Ok(taken) => taken,
            Err(failure) if !control.newton_failed(proposal.t0, proposal.t_next) => {
                return Verdict::Ended(Termination::SolverFailed { t: self.t, failure });
            }
            Err(_) => {
                self.reject(before, tally);
                return Verdict::Retaken;
            }
        };
        let Proposal { t0, t_next, .. } = taken.proposal;
        let integration = &self.integration;
        let error = integration.error_scales.map(|_| integration.step_error);
        if control.accept(t0, t_next, error) {
            tally.steps += 1;
            return Verdict::Kept(taken);
        }
        self.reject(before, tally);
        match control.exhausted() {
            Some(step) => Verdict::Ended(Termination::StepTooSmall { t: t0, step }),
            None => Verdict::Retaken,
        }
    }

    /// A rejected step: the simulation put back to `before`.
    fn reject(&mut self, before: Option<&Snapshot>, tally: &mut Tally) {
        if let Some(before) = before {
            self.restore(before);
        }
        tally.rejected_steps += 1;
    }

    /// Terminate: whether the kept step ends the run: the Newton
    /// budget spent, a non-finite state, a dynamic reel turned back (none
    /// of them sampled: a reel turned back would have a boundary link of
    /// negative rest length).
    fn terminated(&self) -> Option<Termination> {
        if let Some(budget) = self.newton_budget
            && let Some(newton) = self.stepper.newton_stats()
            && newton.iterations > budget
        {
            return Some(Termination::OverBudget {
                t: self.t,
                iterations: newton.iterations,
                budget,
            });
        }
        if let Some(bad) = self.state.first_non_finite() {
            return Some(Termination::Diverged {
                t: self.t,
                node: match bad {
                    NonFinite::Node(i) => Some(i + 1),
                    NonFinite::Body => None,
                },
            });
        }
        Events::reel_rewound(self.model, self.t, &self.state, self.descended)
    }

    /// Settle: on an adaptive plan (a fixed plan settled them as
    /// it stepped), a dynamic reel's event booked and the groups re-decided
    /// at the step's end; a descent restarts the step control. Returns the
    /// number of nodes that left.
    fn settle(
        &mut self,
        taken: Taken,
        control: &mut dyn StepControl,
        sampler: &mut Sampler,
    ) -> usize {
        let left = if sampler.interpolating() {
            if taken.reel_event {
                self.book_reel_event();
            }
            let left = self.settle_groups(taken.proposal.at_event);
            sampler.step_settled(left, taken.reel_event);
            left
        } else {
            taken.left
        };
        if left > 0 {
            control.restart();
        }
        left
    }

    /// Deployed: a dynamic reel's deployment ends at the step that reaches
    /// it, sampled there.
    fn deployed(
        &self,
        sampler: &mut Sampler,
        steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Option<Termination> {
        self.reel_paid_out().then(|| {
            sampler
                .at_run_end(&self.moment(), steps, observers)
                .unwrap_or(Termination::FullyDeployed)
        })
    }

    /// How the run ended (`end`, or the plan's own end) and what it cost.
    fn outcome(
        self,
        end: Option<Termination>,
        plan: &RunPlan,
        tally: Tally,
        wall: Duration,
        cpu_started: Duration,
    ) -> Outcome {
        let termination = end.unwrap_or(if !self.t.is_finite() {
            // the loop's end by a non-finite time: never a completed run
            Termination::Diverged {
                t: self.t,
                node: None,
            }
        } else if plan.ends_fully_deployed {
            Termination::FullyDeployed
        } else {
            Termination::EndTime
        });
        Outcome {
            termination,
            t_end: self.t,
            steps: tally.steps,
            rejected_steps: tally.rejected_steps,
            integrator_steps: self.integration.steps,
            halvings: self.integration.halvings,
            newton: self.stepper.newton_stats(),
            descents: tally.descents,
            wall,
            cpu: thread_cpu_time().saturating_sub(cpu_started),
            angular_momentum: self.angular_momentum(),
        }
    }

    /// One integrator step to `t_next` with the groups as they are. A step
    /// whose implicit iteration fails is retried as two halves, down to
    /// `2^−MAX_HALVINGS` of it, unless the step control takes the failures;
    /// only then does the run fail. With error scales, the step's local
    /// error is kept in the integration's `step_error`.
    pub(super) fn integrate_to(&mut self, t_next: Real) -> Result<(), StepFailure> {
        self.integrate_span(self.t, t_next, 0)
    }

    fn integrate_span(&mut self, t0: Real, t1: Real, depth: u32) -> Result<(), StepFailure> {
        let h = t1 - t0;
        if h > 0.0 {
            match self
                .stepper
                .step(self.model, t0, h, self.descended, &mut self.state)
            {
                Ok(()) => {
                    let integration = &mut self.integration;
                    integration.steps += 1;
                    if let Some(scales) = &integration.error_scales
                        && let Some(error) =
                            self.stepper.local_error(self.model, scales, &self.state)
                    {
                        integration.step_error = integration.step_error.max(error);
                    }
                }
                Err(_) if self.integration.halve_failures && depth < MAX_HALVINGS => {
                    self.integration.halvings += 1;
                    let mid = t0 + 0.5 * h;
                    self.integrate_span(t0, mid, depth + 1)?;
                    return self.integrate_span(mid, t1, depth + 1);
                }
                Err(failure) => return Err(failure),
            }
        }
        self.t = t1;
        if self.bobbin_nodes == BobbinNodes::Law {
            let bobbin = self.model.bobbin_at(t1, &self.state);
            let state = &mut self.state;
            (self.model).place_wound(self.descended, bobbin, &mut state.pos, &mut state.vel);
        }
        Ok(())
    }

    /// What a rejected step must undo.
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            state: self.state.clone(),
            t: self.t,
            descended: self.descended,
            ledgers: self.ledgers,
            deployed_at_event: self.events.deployed_at_event,
        }
    }

    /// Keeps the current simulation in `s` (its buffers reused).
    fn save(&self, s: &mut Snapshot) {
        s.state.clone_from(&self.state);
        s.t = self.t;
        s.descended = self.descended;
        s.ledgers = self.ledgers;
        s.deployed_at_event = self.events.deployed_at_event;
    }

    fn restore(&mut self, s: &Snapshot) {
        self.state.clone_from(&s.state);
        self.t = s.t;
        self.descended = s.descended;
        self.ledgers = s.ledgers;
        self.events.deployed_at_event = s.deployed_at_event;
    }
}

/// The simulation before a step, for a step control that may reject it.
struct Snapshot {
    state: State,
    t: Real,
    descended: usize,
    ledgers: Ledgers,
    deployed_at_event: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Boundary;
    use crate::model::cases;
    use crate::model::stability::StabilityBounds;
    use crate::run::{ObserverError, Sample, StepPlan};

    /// Steps of `h`, `h/2`, `h/4` in turn; every third step it is asked
    /// about is rejected. Logs the ends of the steps it keeps.
    struct Varying {
        h: Real,
        asked: u32,
        kept: Vec<Real>,
    }

    impl StepControl for Varying {
        fn propose(&mut self, t: Real) -> Real {
            t + self.h / [1.0, 2.0, 4.0][(self.asked % 3) as usize]
        }
        fn accept(&mut self, _t: Real, t_next: Real, _error: Option<Real>) -> bool {
            self.asked += 1;
            let keep = !self.asked.is_multiple_of(3);
            if keep {
                self.kept.push(t_next);
            }
            keep
        }
        fn may_reject(&self) -> bool {
            true
        }
    }

    /// Steps to the given ends, in order, keeping every one.
    struct Replay(std::vec::IntoIter<Real>);

    impl StepControl for Replay {
        fn propose(&mut self, _t: Real) -> Real {
            self.0.next().expect("as many steps as logged")
        }
        fn accept(&mut self, _t: Real, _t_next: Real, _error: Option<Real>) -> bool {
            true
        }
        fn may_reject(&self) -> bool {
            false
        }
    }

    #[derive(Default)]
    struct Times(Vec<Real>, Option<State>);

    impl Observer for Times {
        fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
            self.0.push(s.t);
            self.1 = Some(s.state.clone());
            Ok(())
        }
    }

    /// Runs `model` to 2 s under [`Varying`], checks its samples, then
    /// replays its kept steps without rejections: the two runs must agree
    /// bitwise (state and angular-momentum account).
    fn varying_then_replayed(model: &Model) {
        let h = StabilityBounds::of(model).auto_step(0.01);
        let plan = RunPlan {
            steps: StepPlan::Fixed {
                step: h,
                sample_every: 40,
                off_grid: None,
            },
            end_time: 2.0,
            ends_fully_deployed: false,
        };
        let never = AtomicBool::new(false);
        let clock = plan.sample_clock(0.0);
        let mut varying = Varying {
            h: 0.7 * h,
            asked: 0,
            kept: Vec::new(),
        };
        let mut times = Times::default();
        let outcome = Simulation::new(model, Stepping::REFERENCE, 0).drive(
            &mut varying,
            &clock,
            &plan,
            &mut [&mut times],
            &never,
        );
        assert_eq!(outcome.termination, Termination::EndTime);
        assert!(outcome.rejected_steps > 100, "{}", outcome.rejected_steps);
        assert_eq!(outcome.steps as usize, varying.kept.len());
        // 2 s at 3.5 rad/s pay out 7 rad: a descent every Δφ
        let descents = (7.0 / model.delta_phi).floor() as usize;
        assert_eq!(outcome.descents, descents.min(model.nodes() - 2));
        // every sample on its time exactly: t = 0, each clock time, the end
        let expected: Vec<Real> = std::iter::once(0.0)
            .chain((1..).map(|k| clock.time(k)).take_while(|&t| t < 2.0))
            .chain(std::iter::once(2.0))
            .collect();
        assert_eq!(times.0, expected);

        let mut replayed = Times::default();
        let replay = Simulation::new(model, Stepping::REFERENCE, 0).drive(
            &mut Replay(varying.kept.clone().into_iter()),
            &clock,
            &plan,
            &mut [&mut replayed],
            &never,
        );
        assert_eq!(replayed.0, times.0);
        assert_eq!(replayed.1, times.1);
        assert_eq!(replay.angular_momentum, outcome.angular_momentum);
    }

    #[test]
    fn a_varying_step_control_lands_on_every_sample_and_its_rejections_leave_no_trace() {
        // Descents at the end of the step: the step sizes matter (a node
        // leaves up to a step late), so any state a rejection failed to undo
        // would show; with a spacecraft, so would the angular-momentum account.
        varying_then_replayed(&cases::free_unwind(0.2, 30, Boundary::Tangent));
        varying_then_replayed(&cases::heliogyro(0.2, 30, 1e4, 1e-4));
    }
}
