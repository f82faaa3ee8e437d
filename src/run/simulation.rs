//! The loop of one run: stepping, the descent events and the velocity turn,
//! termination, and observers fed with samples (MODEL.md §6, §7).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::integrate::{
    BobbinNodes, DescentEvents, ErrorScales, NewtonFailure, StepControl, Stepper, Stepping,
};
use crate::math::{Isa, Real};
use crate::model::dynamics::{Accelerations, accelerations_of};
use crate::model::energy::{self, Energy, EnergyAccount, Work};
use crate::model::links::{BoundaryEnds, BoundaryLink, boundary_link, link_tension};
use crate::model::metrics;
use crate::model::state::{Components, Endpoint, NonFinite, State};
use crate::model::{Model, Spacecraft, VelocityTurn};
use crate::run::clock::thread_cpu_time;
use crate::run::{
    Diagnostics, Observer, ObserverError, Outcome, RunPlan, Sample, SampleClock, SpinDiagnostics,
    Termination,
};

/// How many times a failing implicit step is halved before the run fails.
pub const MAX_HALVINGS: u32 = 10;

/// How many steps a dynamic reel's exact event may be taken again to land
/// `φ` on its angle after the interpolant's estimate.
pub const EVENT_CORRECTIONS: u32 = 3;

/// The account of the angular momentum `H` (MODEL.md §9) at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngularMomentum {
    /// `H(0)` [kg·m²/s].
    pub initial: Real,
    /// `H(t)` [kg·m²/s].
    pub current: Real,
    /// Sum of the jumps at descent events up to `t` (joining and velocity
    /// turn) [kg·m²/s].
    pub event_jumps: Real,
}

/// What the runner books of `H` as it goes: `H(0)` and the events' jumps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AngularMomentumLedger {
    initial: Real,
    event_jumps: Real,
}

impl AngularMomentum {
    /// `H(t) − H(0) − Σ jumps` [kg·m²/s]: the integration error alone.
    pub fn drift(&self) -> Real {
        self.current - self.initial - self.event_jumps
    }

    /// [`drift`](Self::drift) over `|H(0)|`, or absolute when `H(0) = 0`.
    pub fn relative_drift(&self) -> Real {
        relative(self.drift(), self.initial)
    }

    /// The event jumps over `|H(0)|`, or absolute when `H(0) = 0`.
    pub fn relative_event_jumps(&self) -> Real {
        relative(self.event_jumps, self.initial)
    }
}

/// The blades' torque on the body (15) [N·m] from the boundary link `link`.
fn body_torque(sc: &Spacecraft, link: &BoundaryLink) -> Real {
    crate::model::dynamics::spin_acceleration(sc, link) * sc.inertia
}

/// `x / |scale|`, or `x` itself when the scale is zero.
fn relative(x: Real, scale: Real) -> Real {
    if scale != 0.0 { x / scale.abs() } else { x }
}

/// What the runner books of the energy as it goes: `E(0)` (less the work
/// the state starts with) and the events' jumps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct EnergyLedger {
    initial: Real,
    initial_parts: Energy,
    event_jumps: Real,
}

/// One simulation: the model, its state and the stepper's workspace.
#[derive(Debug, Clone)]
pub struct Simulation<'m> {
    model: &'m Model,
    state: State,
    t: Real,
    descended: usize,
    integrator: Stepper,
    descent_events: DescentEvents,
    bobbin_nodes: BobbinNodes,
    integrator_steps: u64,
    halvings: u64,
    /// Whether a failing implicit step is retried as two halves (else the
    /// failure goes to the step control).
    halve_failures: bool,
    /// The scales of the local error estimate, for an adaptive plan.
    error_scales: Option<ErrorScales>,
    /// The largest local error of the integrator steps since the runner's
    /// step began (a step is split at descents).
    step_error: Real,
    ledger: Option<AngularMomentumLedger>,
    /// The energy account's `E(0)` and jumps (`run.energy_account`).
    energy_ledger: Option<EnergyLedger>,
    metrics_node: usize,
    /// The free nodes' link tensions at the last sample [N] (a buffer for the samples).
    link_tensions: Vec<Real>,
    /// The workspace of the samples between step ends (an adaptive plan).
    interpolated: Option<Box<Interpolation>>,
    /// The state at a fixed step's start, for a dynamic reel's exact
    /// descents (the step is taken again to the event).
    event_start: Option<Box<State>>,
    /// A dynamic reel's exact event reached the full deployment angle.
    deployed_at_event: bool,
    /// The Newton iterations after which the run gives up
    /// ([`Termination::OverBudget`]), if any.
    newton_budget: Option<u64>,
}

impl<'m> Simulation<'m> {
    /// The simulation at `t = 0` with the initial conditions (17). `metrics_node`
    /// is the 0-based node whose `Δυ` is reported.
    pub fn new(model: &'m Model, stepping: Stepping, metrics_node: usize) -> Simulation<'m> {
        Simulation::from_state(model, stepping, 0.0, State::initial(model), metrics_node)
    }

    /// The simulation started from `state` at time `t` [s] (the groups follow
    /// from `φ(t)`; `H` is booked from this state).
    pub fn from_state(
        model: &'m Model,
        stepping: Stepping,
        t: Real,
        state: State,
        metrics_node: usize,
    ) -> Simulation<'m> {
        let descended = model.descended_at(model.bobbin_at(t, &state).0);
        let ledger = model.spacecraft.as_ref().map(|sc| AngularMomentumLedger {
            initial: metrics::angular_momentum(model, sc, &state, descended),
            event_jumps: 0.0,
        });
        let energy_ledger = model.energy_account.then(|| {
            let parts = energy::energy(model, &state, descended, model.bobbin_at(t, &state));
            EnergyLedger {
                initial: parts.total() - state.work.total(),
                initial_parts: parts,
                event_jumps: 0.0,
            }
        });
        Simulation {
            model,
            integrator: Stepper::new(&stepping.method, &state),
            descent_events: stepping.descent_events,
            bobbin_nodes: stepping.bobbin_nodes,
            integrator_steps: 0,
            halvings: 0,
            halve_failures: true,
            error_scales: None,
            step_error: 0.0,
            state,
            t,
            descended,
            ledger,
            energy_ledger,
            metrics_node,
            link_tensions: Vec::with_capacity(model.nodes()),
            interpolated: None,
            event_start: None,
            deployed_at_event: false,
            newton_budget: None,
        }
    }

    /// The simulation ending as [`Termination::OverBudget`] once its Newton
    /// iterations (rejected steps' too) pass `budget`.
    pub fn with_newton_budget(mut self, budget: Option<u64>) -> Simulation<'m> {
        self.newton_budget = budget;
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

    /// The bobbin angle `φ` [rad] and rate `φ̇` [rad/s] now.
    fn bobbin(&self) -> (Real, Real) {
        self.model.bobbin_at(self.t, &self.state)
    }

    /// A dynamic reel turned back past the boundary node's descent angle
    /// (its link's rest length would be negative), as the run's end.
    fn reel_rewound(&self) -> Option<Termination> {
        let model = self.model;
        model.bobbin.law.reel()?;
        let descent_angle = model.descent_angle(self.descended - 1);
        let phi = self.state.reel_angle;
        (phi < descent_angle && !model.is_released(self.descended)).then_some(
            Termination::Rewound {
                t: self.t,
                phi,
                descent_angle,
            },
        )
    }

    /// Whether a dynamic reel has paid the whole thread out, `φ ≥ (n − 1)·Δφ`
    /// or a step ended on that angle as an exact event (a released thread
    /// flies on to the end time).
    fn reel_paid_out(&self) -> bool {
        let model = self.model;
        model.bobbin.law.reel().is_some()
            && !model.release
            && (self.deployed_at_event || self.state.reel_angle >= model.full_deployment_angle())
    }

    /// The angle [rad] of a dynamic reel's next event with exact descents:
    /// the next node's descent angle, or the full deployment's.
    fn next_reel_event_angle(&self) -> Option<Real> {
        let model = self.model;
        if self.descent_events != DescentEvents::Exact || model.bobbin.law.reel().is_none() {
            return None;
        }
        if self.descended < model.max_descended() {
            Some(model.descent_angle(self.descended))
        } else {
            (!model.release && !self.deployed_at_event).then(|| model.full_deployment_angle())
        }
    }

    /// Where in the step just taken from `t0` [s] (state `start`) to now a
    /// dynamic reel first reaches its next event angle: the time [s] at
    /// which the cubic Hermite interpolant of `φ` through both ends' `φ`
    /// and `φ̇` reaches it (bisection to round-off; the interpolant's error
    /// is `O(h⁴)`), or `None` when the step ends short of it.
    fn reel_event_time(&self, start: &State, t0: Real) -> Option<Real> {
        let angle = self.next_reel_event_angle()?;
        let h = self.t - t0;
        let (p0, p1) = (start.reel_angle, self.state.reel_angle);
        // (a non-finite angle reaches no event: the state's check ends the run)
        if p1.is_nan() || p1 < angle || h <= 0.0 {
            return None;
        }
        if p0 >= angle {
            return Some(t0);
        }
        let (m0, m1) = (h * start.reel_rate, h * self.state.reel_rate);
        let cubic = |s: Real| {
            let (s2, s3) = (s * s, s * s * s);
            (2.0 * s3 - 3.0 * s2 + 1.0) * p0
                + (s3 - 2.0 * s2 + s) * m0
                + (3.0 * s2 - 2.0 * s3) * p1
                + (s3 - s2) * m1
        };
        let (mut below, mut above) = (0.0, 1.0);
        while above - below > Real::EPSILON {
            let mid = 0.5 * (below + above);
            if cubic(mid) < angle {
                below = mid;
            } else {
                above = mid;
            }
        }
        Some(t0 + above * h)
    }

    /// Integrates again from `start` at `t0` [s] to where a dynamic reel
    /// reaches its next event angle: to `t_event` [s] (the step's
    /// interpolant's estimate), then to times corrected by Newton's method
    /// on the integrated `φ`, `δt = (angle − φ)/φ̇`, within `[t0, t_max]`,
    /// until `φ` lands on the angle to round-off or
    /// [`EVENT_CORRECTIONS`] more steps are spent (the energy a node
    /// joins with grows as the square of the miss). Returns the time reached.
    fn integrate_to_reel_event(
        &mut self,
        start: &State,
        t0: Real,
        mut t_event: Real,
        t_max: Real,
    ) -> Result<Real, NewtonFailure> {
        let angle = self
            .next_reel_event_angle()
            .expect("a dynamic reel with exact events");
        for correction in 0..=EVENT_CORRECTIONS {
            self.state.clone_from(start);
            self.t = t0;
            self.step_error = 0.0;
            self.integrate_to(t_event)?;
            let (phi, phi_dot) = (self.state.reel_angle, self.state.reel_rate);
            let miss = angle - phi;
            // (a non-finite miss or rate corrects nothing: the state's check
            // ends the run)
            if correction == EVENT_CORRECTIONS
                || !(miss.is_finite() && phi_dot.is_finite())
                || miss.abs() <= 4.0 * Real::EPSILON * angle.abs()
                || phi_dot <= 0.0
            {
                break;
            }
            let corrected = (t_event + miss / phi_dot).clamp(t0, t_max);
            if corrected == t_event {
                break;
            }
            t_event = corrected;
        }
        Ok(t_event)
    }

    /// After a step reached a dynamic reel's event: the full deployment is
    /// booked (the descents are the groups' to settle).
    fn book_reel_event(&mut self) {
        if self.descended >= self.model.max_descended() {
            self.deployed_at_event = true;
        }
    }

    /// Number of descended nodes `D`.
    pub fn descended(&self) -> usize {
        self.descended
    }

    /// Advances to `t_next` [s]: one step with the groups frozen, then the
    /// groups re-decided at its end and the velocity turn applied to each
    /// node that left, in order (MODEL.md §6, §7). With exact descents the
    /// step is first split at every descent time it contains. Returns the
    /// number of nodes that left.
    ///
    /// `t_next` is passed in so that `t = k·h` is not accumulated by repeated
    /// addition.
    pub fn step_to(&mut self, t_next: Real) -> Result<usize, NewtonFailure> {
        let mut left = 0;
        if self.next_reel_event_angle().is_some() {
            // the step, then again to the event where it reached one
            let mut start = self
                .event_start
                .take()
                .unwrap_or_else(|| Box::new(self.state.clone()));
            while self.t < t_next && !self.reel_paid_out() {
                start.as_mut().clone_from(&self.state);
                let t0 = self.t;
                self.integrate_to(t_next)?;
                let Some(t_event) = self.reel_event_time(&start, t0) else {
                    break;
                };
                self.integrate_to_reel_event(&start, t0, t_event, t_next)?;
                self.book_reel_event();
                left += self.settle_groups(self.descended < self.model.max_descended());
            }
            self.event_start = Some(start);
            return Ok(left + self.settle_groups(false));
        }
        if self.descent_events == DescentEvents::Exact {
            while let Some(t_event) = self.next_descent_time()
                && t_event <= t_next
            {
                self.integrate_to(t_event)?;
                left += self.settle_groups(true);
            }
        }
        self.integrate_to(t_next)?;
        Ok(left + self.settle_groups(false))
    }

    /// Re-decides the groups at the current time and applies the velocity
    /// turn to each node that left; `at_event`: the time is the next node's
    /// descent time, so it leaves even where `φ(t*)` rounds below its
    /// descent angle. Returns the number of nodes that left.
    fn settle_groups(&mut self, at_event: bool) -> usize {
        let model = self.model;
        let mut now = model.descended_since(self.descended, self.bobbin().0);
        if at_event {
            now = now.max(self.descended + 1);
        }
        let left = now.saturating_sub(self.descended);
        if left > 0 {
            self.descend(now);
        }
        left
    }

    /// The time of the next node's descent, after the current time by more
    /// than a rounding error; `None` when no node is left to leave.
    fn next_descent_time(&self) -> Option<Real> {
        let model = self.model;
        if self.descended >= model.max_descended() {
            return None;
        }
        let t_event = model
            .bobbin
            .law
            .time_of_angle(model.descent_angle(self.descended))?;
        (t_event > self.t * (1.0 + 1e-12) + Real::MIN_POSITIVE).then_some(t_event)
    }

    /// One integrator step to `t_next` with the groups as they are. A step
    /// whose implicit iteration fails is retried as two halves, down to
    /// `2^−MAX_HALVINGS` of it, unless the step control takes the failures;
    /// only then does the run fail. With error scales, the step's local
    /// error is kept in `step_error`.
    fn integrate_to(&mut self, t_next: Real) -> Result<(), NewtonFailure> {
        self.integrate_span(self.t, t_next, 0)
    }

    fn integrate_span(&mut self, t0: Real, t1: Real, depth: u32) -> Result<(), NewtonFailure> {
        let h = t1 - t0;
        if h > 0.0 {
            match self
                .integrator
                .step(self.model, t0, h, self.descended, &mut self.state)
            {
                Ok(()) => {
                    self.integrator_steps += 1;
                    if let Some(scales) = &self.error_scales
                        && let Some(error) =
                            self.integrator.local_error(self.model, scales, &self.state)
                    {
                        self.step_error = self.step_error.max(error);
                    }
                }
                Err(_) if self.halve_failures && depth < MAX_HALVINGS => {
                    self.halvings += 1;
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
            for i in self.descended..self.model.nodes() {
                let (p, v) = self.model.on_bobbin_at(i, bobbin);
                self.state.pos.set(i, p);
                self.state.vel.set(i, v);
            }
        }
        Ok(())
    }

    /// Moves the boundary to `now` descended nodes, turning the velocities of
    /// the nodes that left and booking the angular-momentum jump.
    fn descend(&mut self, now: usize) {
        let model = self.model;
        let before = self.current_angular_momentum(self.descended);
        let energy_before = self.current_energy(self.descended);
        if model.thread.velocity_turn == VelocityTurn::Follow {
            for i in self.descended.max(1)..now {
                let previous = self.state.vel.get(i - 1);
                let previous_speed = previous.norm();
                if previous_speed > 0.0 {
                    let speed = self.state.vel.get(i).norm();
                    self.state.vel.set(i, previous * (speed / previous_speed));
                }
            }
        }
        self.integrator.nodes_left(self.descended..now);
        self.descended = now;
        let after = self.current_angular_momentum(now);
        if let (Some(ledger), Some(before), Some(after)) = (&mut self.ledger, before, after) {
            ledger.event_jumps += after - before;
        }
        let energy_after = self.current_energy(now);
        if let (Some(ledger), Some(before), Some(after)) =
            (&mut self.energy_ledger, energy_before, energy_after)
        {
            ledger.event_jumps += after.total() - before.total();
        }
    }

    /// The energy now with `descended` nodes off, when it is accounted.
    fn current_energy(&self, descended: usize) -> Option<Energy> {
        self.energy_ledger?;
        Some(energy::energy(
            self.model,
            &self.state,
            descended,
            self.bobbin(),
        ))
    }

    /// The energy account now (`run.energy_account`).
    pub fn energy_account(&self) -> Option<EnergyAccount> {
        let ledger = self.energy_ledger?;
        let current = self.current_energy(self.descended)?;
        Some(EnergyAccount {
            initial: ledger.initial,
            initial_parts: ledger.initial_parts,
            current_parts: current,
            work: self.state.work,
            event_jumps: ledger.event_jumps,
        })
    }

    fn current_angular_momentum(&self, descended: usize) -> Option<Real> {
        let sc = self.model.spacecraft.as_ref()?;
        Some(metrics::angular_momentum(
            self.model,
            sc,
            &self.state,
            descended,
        ))
    }

    /// The angular-momentum account now, with a spacecraft.
    pub fn angular_momentum(&self) -> Option<AngularMomentum> {
        let ledger = self.ledger?;
        Some(AngularMomentum {
            initial: ledger.initial,
            current: self.current_angular_momentum(self.descended)?,
            event_jumps: ledger.event_jumps,
        })
    }

    /// The diagnostics of the current state.
    pub fn diagnostics(&self) -> Diagnostics {
        let model = self.model;
        let (phi, _) = self.bobbin();
        let (delta_upsilon, lag) = if self.metrics_node < self.descended {
            let (angle, lag) =
                metrics::delta_upsilon(model, phi, &self.state.pos.get(self.metrics_node));
            (Some(angle), Some(lag))
        } else {
            (None, None)
        };
        let link = self.boundary_link_of(self.t, &self.state);
        let deployed_length = model.paid_out(phi);
        let spin = match (&model.spacecraft, self.angular_momentum()) {
            (Some(sc), Some(am)) => Some(SpinDiagnostics {
                spin_rate: self.state.spin_rate,
                spin_angle: self.state.spin_angle,
                spin_rate_eq18: metrics::spin_rate_eq18(model, sc, am.initial, deployed_length),
                torque: body_torque(sc, &link),
                angular_momentum: am,
            }),
            _ => None,
        };
        Diagnostics {
            deployed_length,
            delta_upsilon,
            lag,
            boundary_tension: link.tension,
            max_offline: metrics::max_offline(model, &self.state, self.descended),
            spin,
            energy: self.energy_account(),
        }
    }

    fn notify(
        &mut self,
        step: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Result<(), ObserverError> {
        self.notify_with(step, observers, None)
    }

    /// [`notify`](Self::notify), with the sample's tensions (and the body's
    /// torque) `tensions` where given instead of the state's own.
    fn notify_with(
        &mut self,
        step: u64,
        observers: &mut [&mut dyn Observer],
        tensions: Option<&Tensions>,
    ) -> Result<(), ObserverError> {
        let mut diagnostics = self.diagnostics();
        match tensions {
            Some(given) => {
                diagnostics.boundary_tension = given.boundary;
                if let Some(spin) = &mut diagnostics.spin {
                    spin.torque = given.torque;
                }
                self.link_tensions.clone_from(&given.links);
            }
            None => {
                let mut links = std::mem::take(&mut self.link_tensions);
                self.free_link_tensions(&self.state, &mut links);
                self.link_tensions = links;
            }
        }
        let sample = Sample {
            t: self.t,
            step,
            phi: self.bobbin().0,
            descended: self.descended,
            state: &self.state,
            diagnostics: &diagnostics,
            link_tensions: &self.link_tensions,
        };
        observers.iter_mut().try_for_each(|o| o.sample(&sample))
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

    /// [`run`](Self::run) with the step control and sample clock given.
    fn drive(
        mut self,
        control: &mut dyn StepControl,
        clock: &SampleClock,
        plan: &RunPlan,
        observers: &mut [&mut dyn Observer],
        stop: &AtomicBool,
    ) -> Outcome {
        let started = Instant::now();
        let cpu_started = thread_cpu_time();
        let t_start = self.t;
        let (mut descents, mut steps, mut rejected_steps) = (0, 0u64, 0u64);
        let mut next_sample = 1u64;
        let mut last_sample = t_start;
        let interpolating = plan.interpolates_samples();
        // whether the step's start is on the smooth motion (not the initial
        // state, not just after a descent)
        let mut smooth_start = false;
        let mut termination = None;
        self.halve_failures = !control.may_reject();
        self.error_scales = plan.error_scales();
        // the state before each step, for a control that may reject it
        let mut before = control.may_reject().then(|| self.snapshot());
        if let Err(e) = self.notify(0, observers) {
            termination = Some(Termination::ObserverFailed {
                t: t_start,
                message: e.to_string(),
            });
        }
        while termination.is_none() && self.t < plan.end_time {
            if stop.load(Ordering::Relaxed) {
                termination = Some(Termination::Interrupted { t: self.t });
                break;
            }
            let t = self.t;
            let mut t_next = control.propose(t).min(plan.end_time);
            let mut at_event = false;
            if interpolating {
                // a step is not cut by the samples, which are interpolated,
                // but ends at a kink of the bobbin law and at a descent: the
                // solution is smooth within it
                if let Some(t_kink) = self.model.bobbin.law.next_breakpoint(t) {
                    t_next = t_next.min(t_kink);
                }
                if self.descent_events == DescentEvents::Exact
                    && let Some(t_event) = self.next_descent_time()
                    && t_event <= t_next
                {
                    t_next = t_event;
                    at_event = true;
                }
            } else {
                t_next = t_next.min(clock.time(next_sample));
            }
            if let Some(before) = &mut before {
                self.save(before);
            }
            self.step_error = 0.0;
            let mut advanced = if interpolating {
                self.integrate_to(t_next).map(|()| 0)
            } else {
                self.step_to(t_next)
            };
            // a dynamic reel's exact event within the step: the step again, to it
            let mut reel_event = false;
            if interpolating
                && advanced.is_ok()
                && let Some(start) = &before
                && let Some(t_event) = self.reel_event_time(&start.state, t)
            {
                at_event = self.descended < self.model.max_descended();
                reel_event = true;
                advanced = self
                    .integrate_to_reel_event(&start.state, t, t_event, t_next)
                    .map(|t_reached| {
                        t_next = t_reached;
                        0
                    });
            }
            let mut left = match advanced {
                Ok(left) => left,
                Err(_) if control.newton_failed(t, t_next) => {
                    if let Some(before) = &before {
                        self.restore(before);
                    }
                    rejected_steps += 1;
                    continue;
                }
                Err(failure) => {
                    termination = Some(Termination::SolverFailed { t: self.t, failure });
                    break;
                }
            };
            let error = self.error_scales.map(|_| self.step_error);
            if !control.accept(t, t_next, error) {
                if let Some(before) = &before {
                    self.restore(before);
                }
                rejected_steps += 1;
                if let Some(step) = control.exhausted() {
                    termination = Some(Termination::StepTooSmall { t, step });
                }
                continue;
            }
            steps += 1;
            if let Some(budget) = self.newton_budget
                && let Some(newton) = self.integrator.newton_stats()
                && newton.iterations > budget
            {
                termination = Some(Termination::OverBudget {
                    t: self.t,
                    iterations: newton.iterations,
                    budget,
                });
                break;
            }
            if let Some(bad) = self.state.first_non_finite() {
                termination = Some(Termination::Diverged {
                    t: self.t,
                    node: match bad {
                        NonFinite::Node(i) => Some(i + 1),
                        NonFinite::Body => None,
                    },
                });
                break;
            }
            // (not sampled: its boundary link would have a negative rest length)
            if let Some(rewound) = self.reel_rewound() {
                termination = Some(rewound);
                break;
            }
            if interpolating && let Some(start) = &before {
                // the samples within the step, then the groups at its end
                while termination.is_none()
                    && let sample_time = clock.time(next_sample)
                    && sample_time < t_next
                {
                    next_sample += 1;
                    last_sample = sample_time;
                    if let Err(e) = self.notify_between(
                        &start.state,
                        smooth_start,
                        t,
                        sample_time,
                        steps,
                        observers,
                    ) {
                        termination = Some(Termination::ObserverFailed {
                            t: sample_time,
                            message: e.to_string(),
                        });
                    }
                }
                if reel_event {
                    self.book_reel_event();
                }
                left = self.settle_groups(at_event);
                smooth_start = left == 0 && !reel_event;
            }
            if left > 0 {
                control.restart();
            }
            descents += left;
            let sample_time = clock.time(next_sample);
            if termination.is_none() && sample_time <= t_next && sample_time > last_sample {
                next_sample += 1;
                last_sample = sample_time;
                if let Err(e) = self.notify(steps, observers) {
                    termination = Some(Termination::ObserverFailed {
                        t: self.t,
                        message: e.to_string(),
                    });
                }
            }
            if termination.is_none() && self.reel_paid_out() {
                // a dynamic reel's deployment ends at the step that reaches
                // it, sampled there
                termination = Some(Termination::FullyDeployed);
                if last_sample < self.t
                    && let Err(e) = self.notify(steps, observers)
                {
                    termination = Some(Termination::ObserverFailed {
                        t: self.t,
                        message: e.to_string(),
                    });
                }
            }
        }
        if termination.is_none() && !self.t.is_finite() {
            // the loop's end by a non-finite time: never a completed run
            termination = Some(Termination::Diverged {
                t: self.t,
                node: None,
            });
        }
        let termination = termination.unwrap_or(if plan.ends_fully_deployed {
            Termination::FullyDeployed
        } else {
            Termination::EndTime
        });
        Outcome {
            termination,
            t_end: self.t,
            steps,
            rejected_steps,
            integrator_steps: self.integrator_steps,
            halvings: self.halvings,
            newton: self.integrator.newton_stats(),
            descents,
            wall: started.elapsed(),
            cpu: thread_cpu_time().saturating_sub(cpu_started),
            angular_momentum: self.angular_momentum(),
        }
    }

    /// The tensions [N] of the free nodes' links of `state` (with the
    /// current groups) into `out`: the links before the boundary node, or
    /// all but the root's once every node is off (the root's link is the
    /// boundary one, gone).
    fn free_link_tensions(&self, state: &State, out: &mut Vec<Real>) {
        let n = state.nodes();
        let free = if self.descended == n {
            n - 1
        } else {
            self.descended - 1
        };
        out.clear();
        out.extend((0..free).map(|i| link_tension(self.model, i, &state.pos, &state.vel)));
    }

    /// The boundary link of `state` at time `t` [s] with the current groups.
    fn boundary_link_of(&self, t: Real, state: &State) -> BoundaryLink {
        let (phi, phi_dot) = self.model.bobbin_at(t, state);
        boundary_link(
            self.model,
            self.descended,
            phi,
            phi_dot,
            &BoundaryEnds::of_components(self.descended, &state.pos, &state.vel),
        )
    }

    /// The tensions and the body's torque of `state` at time `t` [s] (a
    /// step's end), into `out`.
    fn step_end_tensions(&self, t: Real, state: &State, out: &mut Tensions) {
        let link = self.boundary_link_of(t, state);
        out.boundary = link.tension;
        out.torque = self
            .model
            .spacecraft
            .as_ref()
            .map_or(0.0, |sc| body_torque(sc, &link));
        self.free_link_tensions(state, &mut out.links);
    }

    /// Feeds the observers the sample at `t_sample` [s], between the step's
    /// start `t0` (state `start`) and its end (the current state), by the
    /// Hermite interpolant of the two states and their accelerations (the
    /// start's only where `smooth_start`: not after a descent); the groups
    /// are those of the whole step (a step ends at a descent); the nodes on
    /// the bobbin at their law's place when [`BobbinNodes::Law`] holds. The
    /// tensions (and the body's torque) are the step ends' own, linear in
    /// time between them: the stiff links' stretch (1e-10 m at `c = 1e7`)
    /// is below the interpolant's error, and the tension of the interpolated
    /// positions would be noise (on paper-heliogyro with sdirk2, −1.32 to
    /// +0.18 N where RK4 samples −0.001 to 0.021 N).
    fn notify_between(
        &mut self,
        start: &State,
        smooth_start: bool,
        t0: Real,
        t_sample: Real,
        step: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Result<(), ObserverError> {
        let model = self.model;
        let h = self.t - t0;
        let mut between = self.interpolated.take().unwrap_or_else(|| {
            Box::new(Interpolation {
                state: start.clone(),
                isa: Isa::best(),
                start: Accelerations::new(model.nodes()),
                end: Accelerations::new(model.nodes()),
                step: (Real::NAN, Real::NAN),
                tensions: Default::default(),
                power: (Work::default(), Work::default()),
                forces_scratch: Components::zeros(model.nodes()),
            })
        });
        if between.step != (t0, self.t) {
            between.step = (t0, self.t);
            let [start_tensions, end_tensions, _] = &mut between.tensions;
            self.step_end_tensions(t0, start, start_tensions);
            self.step_end_tensions(self.t, &self.state, end_tensions);
            accelerations_of(
                between.isa,
                model,
                t0,
                self.descended,
                start,
                &mut between.start,
            );
            accelerations_of(
                between.isa,
                model,
                self.t,
                self.descended,
                &self.state,
                &mut between.end,
            );
            if model.energy_account {
                let mut power = |t: Real, state: &State| {
                    energy::power(
                        model,
                        t,
                        model.bobbin_at(t, state),
                        self.descended,
                        &state.pos,
                        &state.vel,
                        state.spin_rate,
                        &mut between.forces_scratch,
                    )
                };
                between.power = (power(t0, start), power(self.t, &self.state));
            }
        }
        let Interpolation {
            state: interpolated,
            start: start_acc,
            end: end_acc,
            ..
        } = &mut *between;
        // after a descent (or at the start) the state is off the slow
        // manifold: the stiff links' accelerations there are not those of
        // the step's smooth motion, which the interpolant then does without
        interpolated.interpolate(
            Endpoint {
                state: start,
                acc: smooth_start.then_some(&*start_acc),
            },
            Endpoint {
                state: &self.state,
                acc: Some(&*end_acc),
            },
            h,
            (t_sample - t0) / h,
        );
        if self.bobbin_nodes == BobbinNodes::Law {
            let bobbin = model.bobbin_at(t_sample, interpolated);
            for i in self.descended..model.nodes() {
                let (p, v) = model.on_bobbin_at(i, bobbin);
                interpolated.pos.set(i, p);
                interpolated.vel.set(i, v);
            }
        }
        if model.energy_account {
            // the work by the cubic through its values and its power at both ends
            let s = (t_sample - t0) / h;
            let (p0, p1) = between.power;
            let (w0, w1) = (start.work, self.state.work);
            let cubic = |w0: Real, p0: Real, w1: Real, p1: Real| {
                let s2 = s * s;
                let s3 = s2 * s;
                (2.0 * s3 - 3.0 * s2 + 1.0) * w0
                    + (s3 - 2.0 * s2 + s) * h * p0
                    + (3.0 * s2 - 2.0 * s3) * w1
                    + (s3 - s2) * h * p1
            };
            between.state.work = Work {
                drive: cubic(w0.drive, p0.drive, w1.drive, p1.drive),
                damping: cubic(w0.damping, p0.damping, w1.damping, p1.damping),
                forces: cubic(w0.forces, p0.forces, w1.forces, p1.forces),
            };
        }
        let s = (t_sample - t0) / h;
        let [start_tensions, end_tensions, sampled_tensions] = &mut between.tensions;
        let linear = |a: Real, b: Real| a + (b - a) * s;
        sampled_tensions.boundary = linear(start_tensions.boundary, end_tensions.boundary);
        sampled_tensions.torque = linear(start_tensions.torque, end_tensions.torque);
        sampled_tensions.links.clear();
        sampled_tensions.links.extend(
            start_tensions
                .links
                .iter()
                .zip(&end_tensions.links)
                .map(|(&a, &b)| linear(a, b)),
        );
        std::mem::swap(&mut self.state, &mut between.state);
        let t_end = std::mem::replace(&mut self.t, t_sample);
        let sampled = self.notify_with(step, observers, Some(&between.tensions[2]));
        std::mem::swap(&mut self.state, &mut between.state);
        self.t = t_end;
        self.interpolated = Some(between);
        sampled
    }

    /// What a rejected step must undo.
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            state: self.state.clone(),
            t: self.t,
            descended: self.descended,
            ledger: self.ledger,
        }
    }

    /// Keeps the current simulation in `s` (its buffers reused).
    fn save(&self, s: &mut Snapshot) {
        s.state.clone_from(&self.state);
        s.t = self.t;
        s.descended = self.descended;
        s.ledger = self.ledger;
    }

    fn restore(&mut self, s: &Snapshot) {
        self.state.clone_from(&s.state);
        self.t = s.t;
        self.descended = s.descended;
        self.ledger = s.ledger;
    }
}

/// The workspace of the samples between step ends.
#[derive(Debug, Clone)]
struct Interpolation {
    /// The interpolated state.
    state: State,
    isa: Isa,
    /// The accelerations at the step's start and end.
    start: Accelerations,
    end: Accelerations,
    /// The start and end [s] of the step they are of.
    step: (Real, Real),
    /// The tensions at the step's start and end, and at the sample.
    tensions: [Tensions; 3],
    /// The energy account's power [W] at the step's start and end, and the
    /// forces' scratch (`run.energy_account`).
    power: (Work, Work),
    forces_scratch: Components,
}

/// The tensions a sample reports: the boundary link's [N], the body's
/// torque from it [N·m] (0 without a spacecraft), the free nodes' links [N].
#[derive(Debug, Clone, Default)]
struct Tensions {
    boundary: Real,
    torque: Real,
    links: Vec<Real>,
}

/// The simulation before a step, for a step control that may reject it.
struct Snapshot {
    state: State,
    t: Real,
    descended: usize,
    ledger: Option<AngularMomentumLedger>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Boundary;
    use crate::model::cases;
    use crate::model::stability::StabilityBounds;
    use crate::run::StepPlan;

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
