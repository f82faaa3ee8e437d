//! The loop of one run: stepping, the descent events and the velocity turn,
//! termination, and observers fed with samples (MODEL.md §6, §7).
//!
//! Observers (writers, progress, metric recorders) only see [`Sample`]s; they
//! never reach into the physics, and the runner knows nothing of file formats.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::dynamics::{NonFinite, State, boundary_link};
use crate::integrator::{Method, NewtonFailure, NewtonStats, Stepper};
use crate::math::Real;
use crate::metrics;
use crate::model::{Model, VelocityTurn};

/// How a run is stepped and sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunPlan {
    /// Fixed RK4 step `h` [s].
    pub step: Real,
    /// End time [s]: full deployment or the given end time, whichever is first.
    pub end_time: Real,
    /// Whether `end_time` is the full deployment (rather than a given end time).
    pub ends_fully_deployed: bool,
    /// A sample every this many steps (plus the first and the last state).
    pub sample_every: u64,
}

impl RunPlan {
    /// Number of steps the run takes (the last one may be shorter than `step`).
    pub fn steps(&self) -> u64 {
        steps_to(self.end_time, self.step)
    }
}

/// Number of steps of size `h` to reach `end`, the last shortened to land on it;
/// a remainder below `1e−9·h` is dropped.
fn steps_to(end: Real, h: Real) -> u64 {
    let whole = (end / h).floor();
    let rest = end - whole * h;
    whole as u64 + u64::from(rest > 1e-9 * h)
}

/// How many times a failing implicit step is halved before the run fails.
pub const MAX_HALVINGS: u32 = 10;

/// How a run integrates: the method, how descent events are timed, and how
/// the nodes on the bobbin move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepping {
    pub method: Method,
    /// Split a step at each node's descent time `φ(t*) = (i − 1)·Δφ`
    /// (MODEL.md §7's option) instead of deciding the groups at the step's end.
    pub exact_descents: bool,
    pub bobbin_nodes: BobbinNodes,
}

/// How the nodes on the bobbin move (MODEL.md §5, (2)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BobbinNodes {
    /// Their accelerations (2) are integrated like any others (MODEL.md as
    /// written). The method's error on the circle then accumulates until the
    /// node leaves: negligible with RK4, a phase lag of O(h²) over the run with
    /// a second-order method, which the stiff boundary link turns into a kick
    /// at the descent.
    Integrated,
    /// Integrated, then set to the law's position and velocity (2) at the end
    /// of every step: exact while `φ(t)` is prescribed.
    Law,
}

impl BobbinNodes {
    /// The scenario name.
    pub fn name(&self) -> &'static str {
        match self {
            BobbinNodes::Integrated => "integrated",
            BobbinNodes::Law => "law",
        }
    }
}

impl Stepping {
    /// The scenario name of the descent-event timing.
    pub fn descent_events_name(&self) -> &'static str {
        if self.exact_descents {
            "exact"
        } else {
            "end_of_step"
        }
    }

    /// The paper's reference: RK4, groups decided at the end of each step,
    /// the nodes on the bobbin integrated.
    pub const REFERENCE: Stepping = Stepping {
        method: Method::Rk4,
        exact_descents: false,
        bobbin_nodes: BobbinNodes::Integrated,
    };
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Termination {
    /// The thread is fully paid out, `φ ≥ (n − 1)·Δφ`.
    FullyDeployed,
    /// The given end time was reached first.
    EndTime,
    /// The state went non-finite after the step ending at `t` [s]; `node` is the
    /// first bad node (1-based), `None` for the body.
    Diverged { t: Real, node: Option<usize> },
    /// The implicit integrator's Newton iteration did not converge in the
    /// step from `t` [s].
    SolverFailed { t: Real, failure: NewtonFailure },
    /// The stop flag was raised; the run ended at `t` [s].
    Interrupted { t: Real },
    /// An observer failed (e.g. a write error).
    ObserverFailed { t: Real, message: String },
    /// The run panicked (a defect of the simulator, isolated to this run).
    Panicked { message: String },
}

impl Termination {
    /// The short status word written to the results.
    pub fn status(&self) -> &'static str {
        match self {
            Termination::FullyDeployed | Termination::EndTime => "completed",
            Termination::Diverged { .. } | Termination::SolverFailed { .. } => "diverged",
            Termination::Interrupted { .. } => "interrupted",
            Termination::ObserverFailed { .. } | Termination::Panicked { .. } => "error",
        }
    }

    /// A human-readable message.
    pub fn message(&self) -> String {
        match self {
            Termination::FullyDeployed => "fully deployed".into(),
            Termination::EndTime => "end time reached".into(),
            Termination::Diverged {
                t,
                node: Some(node),
            } => {
                format!("state of node {node} went non-finite in the step ending at t = {t:.9} s")
            }
            Termination::Diverged { t, node: None } => {
                format!("body spin went non-finite in the step ending at t = {t:.9} s")
            }
            Termination::SolverFailed { t, failure } => format!(
                "Newton iteration of stage {} did not converge in the step from t = {t:.9} s, \
                 halved {MAX_HALVINGS} times ({} iterations, last update {:e} m); use a smaller \
                 integrator.step or a larger integrator.newton_tolerance",
                failure.stage, failure.iterations, failure.last_update
            ),
            Termination::Interrupted { t } => format!("interrupted at t = {t:.6} s"),
            Termination::ObserverFailed { t, message } => {
                format!("output failed at t = {t:.6} s: {message}")
            }
            Termination::Panicked { message } => format!("internal error (panic): {message}"),
        }
    }
}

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

/// `x / |scale|`, or `x` itself when the scale is zero.
fn relative(x: Real, scale: Real) -> Real {
    if scale != 0.0 { x / scale.abs() } else { x }
}

/// What observers are given at each sample.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    /// Time [s].
    pub t: Real,
    /// Steps taken so far.
    pub step: u64,
    /// Bobbin angle `φ` [rad].
    pub phi: Real,
    /// Number of descended nodes `D`.
    pub descended: usize,
    /// The whole state.
    pub state: &'a State,
    /// Derived quantities.
    pub diagnostics: &'a Diagnostics,
}

/// Quantities derived from a state at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// Deployed length `r·φ` [m].
    pub deployed_length: Real,
    /// `Δυ` of the chosen node [rad], `None` while it is on the bobbin.
    pub dv: Option<Real>,
    /// Signed lag of the chosen node [rad], `None` while it is on the bobbin.
    pub lag: Option<Real>,
    /// Axial tension of the boundary link [N].
    pub boundary_tension: Real,
    /// Largest distance of a descended node from `y = 0, z = r` [m].
    pub max_offline: Real,
    /// Spacecraft quantities, when there is one.
    pub spin: Option<SpinDiagnostics>,
}

/// The spacecraft part of [`Diagnostics`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpinDiagnostics {
    /// `Ω` [rad/s].
    pub spin_rate: Real,
    /// `ψ` [rad].
    pub spin_angle: Real,
    /// `Ω_18(r·φ)` [rad/s].
    pub spin_rate_eq18: Real,
    /// Torque on the body `M` (15) [N·m].
    pub torque: Real,
    /// The angular-momentum account.
    pub angular_momentum: AngularMomentum,
}

/// An error an observer reports; it ends the run with [`Termination::ObserverFailed`].
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// Something fed with the run's samples (a writer, a recorder, a progress bar).
pub trait Observer {
    /// Called at `t = 0`, every `sample_every` steps, and at the last state.
    fn on_sample(&mut self, sample: &Sample<'_>) -> Result<(), ObserverError>;
}

/// How a run ended and what it cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub termination: Termination,
    /// Time reached [s].
    pub t_end: Real,
    /// Steps taken.
    pub steps: u64,
    /// Integrator steps taken: `steps` plus the splits at descent times and
    /// the halves of failed implicit steps.
    pub integrator_steps: u64,
    /// Implicit steps whose iteration failed and were halved.
    pub halvings: u64,
    /// The implicit integrator's Newton counts.
    pub newton: Option<NewtonStats>,
    /// Nodes that left the bobbin during the run.
    pub descents: usize,
    /// Wall time of the loop, observers included.
    pub wall: Duration,
    /// The final angular-momentum account, with a spacecraft.
    pub angular_momentum: Option<AngularMomentum>,
}

/// One simulation: the model, its state and the stepper's workspace.
#[derive(Debug, Clone)]
pub struct Simulation<'m> {
    model: &'m Model,
    state: State,
    t: Real,
    descended: usize,
    integrator: Stepper,
    exact_descents: bool,
    bobbin_nodes: BobbinNodes,
    integrator_steps: u64,
    halvings: u64,
    ledger: Option<AngularMomentumLedger>,
    metrics_node: usize,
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
        let descended = model.descended_at(model.bobbin.law.kinematics(t).phi);
        let ledger = model.spacecraft.as_ref().map(|sc| AngularMomentumLedger {
            initial: metrics::angular_momentum(model, sc, &state, descended),
            event_jumps: 0.0,
        });
        Simulation {
            model,
            integrator: Stepper::new(&stepping.method, &state),
            exact_descents: stepping.exact_descents,
            bobbin_nodes: stepping.bobbin_nodes,
            integrator_steps: 0,
            halvings: 0,
            state,
            t,
            descended,
            ledger,
            metrics_node,
        }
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

    /// Advances to `t_next` [s]: one step with the groups frozen, then the
    /// groups re-decided at its end and the velocity turn applied to each
    /// node that left, in order (MODEL.md §6, §7). With exact descents the
    /// step is first split at every descent time it contains. Returns the
    /// number of nodes that left.
    ///
    /// `t_next` is passed in so that `t = k·h` is not accumulated by repeated
    /// addition.
    pub fn step_to(&mut self, t_next: Real) -> Result<usize, NewtonFailure> {
        let model = self.model;
        let mut left = 0;
        if self.exact_descents {
            while let Some(t_event) = self.next_descent_time()
                && t_event < t_next
            {
                self.integrate_to(t_event)?;
                // φ(t*) may round below the descent angle: the node leaves now.
                let now = model
                    .descended_at(model.bobbin.law.kinematics(t_event).phi)
                    .max(self.descended + 1);
                left += now - self.descended;
                self.descend(now);
            }
        }
        self.integrate_to(t_next)?;
        let now = model.descended_at(model.bobbin.law.kinematics(t_next).phi);
        if now > self.descended {
            left += now - self.descended;
            self.descend(now);
        }
        Ok(left)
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
    /// `2^−MAX_HALVINGS` of it; only then does the run fail.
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
                Ok(()) => self.integrator_steps += 1,
                Err(_) if depth < MAX_HALVINGS => {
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
            for i in self.descended..self.model.nodes() {
                let (p, v) = self.model.on_bobbin(i, t1);
                self.state.pos[i] = p;
                self.state.vel[i] = v;
            }
        }
        Ok(())
    }

    /// Moves the boundary to `now` descended nodes, turning the velocities of
    /// the nodes that left and booking the angular-momentum jump.
    fn descend(&mut self, now: usize) {
        let model = self.model;
        let before = self.current_angular_momentum(self.descended);
        if model.thread.velocity_turn == VelocityTurn::Follow {
            for i in self.descended.max(1)..now {
                let previous = self.state.vel[i - 1];
                let previous_speed = previous.norm();
                if previous_speed > 0.0 {
                    let speed = self.state.vel[i].norm();
                    self.state.vel[i] = previous * (speed / previous_speed);
                }
            }
        }
        self.descended = now;
        let after = self.current_angular_momentum(now);
        if let (Some(ledger), Some(before), Some(after)) = (&mut self.ledger, before, after) {
            ledger.event_jumps += after - before;
        }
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
        let k = model.bobbin.law.kinematics(self.t);
        let (dv, lag) = if self.metrics_node < self.descended {
            let (dv, lag) = metrics::delta_upsilon(model, &self.state.pos[self.metrics_node]);
            (Some(dv), Some(lag))
        } else {
            (None, None)
        };
        let link = boundary_link(
            model,
            self.descended,
            k.phi,
            k.phi_dot,
            &self.state.pos,
            &self.state.vel,
        );
        let deployed_length = model.bobbin.radius * k.phi;
        let spin = match (&model.spacecraft, self.angular_momentum()) {
            (Some(sc), Some(am)) => Some(SpinDiagnostics {
                spin_rate: self.state.spin_rate,
                spin_angle: self.state.spin_angle,
                spin_rate_eq18: metrics::spin_rate_eq18(model, sc, am.initial, deployed_length),
                torque: crate::dynamics::spin_acceleration(sc, &link) * sc.inertia,
                angular_momentum: am,
            }),
            _ => None,
        };
        Diagnostics {
            deployed_length,
            dv,
            lag,
            boundary_tension: link.tension,
            max_offline: metrics::max_offline(model, &self.state, self.descended),
            spin,
        }
    }

    fn notify(&self, step: u64, observers: &mut [&mut dyn Observer]) -> Result<(), ObserverError> {
        let diagnostics = self.diagnostics();
        let sample = Sample {
            t: self.t,
            step,
            phi: self.model.bobbin.law.kinematics(self.t).phi,
            descended: self.descended,
            state: &self.state,
            diagnostics: &diagnostics,
        };
        observers.iter_mut().try_for_each(|o| o.on_sample(&sample))
    }

    /// Runs to `plan.end_time`, feeding `observers`; stops at the next step once
    /// `stop` is raised. A non-finite state ends the run at once as
    /// [`Termination::Diverged`]; the diverged state is not sampled.
    ///
    /// Steps land on `t_start + k·h`, `t_start` the simulation's time when the
    /// run starts; the last is shortened to land on `plan.end_time`.
    pub fn run(
        mut self,
        plan: &RunPlan,
        observers: &mut [&mut dyn Observer],
        stop: &AtomicBool,
    ) -> Outcome {
        let started = Instant::now();
        let t_start = self.t;
        let total = steps_to(plan.end_time - t_start, plan.step);
        let mut descents = 0;
        let mut step = 0u64;
        let mut termination = None;
        if let Err(e) = self.notify(0, observers) {
            termination = Some(Termination::ObserverFailed {
                t: t_start,
                message: e.to_string(),
            });
        }
        while termination.is_none() && step < total {
            if stop.load(Ordering::Relaxed) {
                termination = Some(Termination::Interrupted { t: self.t });
                break;
            }
            step += 1;
            let t_next = if step == total {
                plan.end_time
            } else {
                t_start + step as Real * plan.step
            };
            match self.step_to(t_next) {
                Ok(left) => descents += left,
                Err(failure) => {
                    termination = Some(Termination::SolverFailed { t: self.t, failure });
                    break;
                }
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
            if (step.is_multiple_of(plan.sample_every) || step == total)
                && let Err(e) = self.notify(step, observers)
            {
                termination = Some(Termination::ObserverFailed {
                    t: self.t,
                    message: e.to_string(),
                });
            }
        }
        let termination = termination.unwrap_or(if plan.ends_fully_deployed {
            Termination::FullyDeployed
        } else {
            Termination::EndTime
        });
        Outcome {
            termination,
            t_end: self.t,
            steps: step,
            integrator_steps: self.integrator_steps,
            halvings: self.halvings,
            newton: self.integrator.newton_stats(),
            descents,
            wall: started.elapsed(),
            angular_momentum: self.angular_momentum(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::steps_to;

    #[test]
    fn last_step_lands_on_the_end() {
        assert_eq!(steps_to(1.0, 0.25), 4);
        assert_eq!(steps_to(1.0, 0.3), 4);
        assert_eq!(steps_to(0.1, 0.1), 1);
    }
}
