//! Scenarios run as a user runs them: one with its observers ([`Run`], the
//! one entry point every caller uses — the sweep, the speed/accuracy study,
//! the cost estimates, the benchmark and the tests), grids of them in
//! parallel with resume and shards ([`sweep`]), the speed/accuracy study
//! ([`tradeoff`]), cost estimates ([`plan`]) and the benchmark ([`bench`]).

pub mod bench;
pub mod directory;
pub mod plan;
pub mod shard;
pub mod sweep;
pub mod tradeoff;

use std::num::NonZeroUsize;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use crate::integrate::Stepping;
use crate::math::Real;
use crate::model::state::State;
use crate::run::estimate::{Companion, ErrorEstimate, EstimateReport};
use crate::run::record::{RunRecord, Summary};
use crate::run::{
    Observer, ObserverError, Outcome, RunEnd, RunPlan, Sample, Simulation, Status, Termination,
};
use crate::scenario::Scenario;

/// The most worker threads per core a batch starts (a run is CPU-bound:
/// more only share the cores, and tens of thousands abort the process).
pub const MAX_WORKERS_PER_CORE: usize = 4;

/// The worker threads of a batch: as many as asked, at most
/// [`MAX_WORKERS_PER_CORE`] per core; else one per core.
pub fn workers(requested: Option<NonZeroUsize>) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, NonZeroUsize::get);
    requested.map_or(cores, |r| r.get().min(MAX_WORKERS_PER_CORE * cores))
}

/// A pool of `workers` threads.
pub fn pool(workers: usize) -> Result<rayon::ThreadPool, sweep::SweepError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()
        .map_err(|e| sweep::SweepError::Threads {
            jobs: workers,
            message: e.to_string(),
        })
}

/// One run of a scenario, from its initial conditions to its end unless told
/// otherwise.
#[derive(Debug, Clone)]
pub struct Run<'s> {
    scenario: &'s Scenario,
    start: Option<(Real, State)>,
    plan: RunPlan,
    /// The setting the run's error is estimated against (`run.error_estimate`).
    companion: Option<Companion>,
}

/// What a run gives back: its summary, the record it was computed from, and
/// how the loop ended.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub summary: Summary,
    pub record: RunRecord,
    pub outcome: Outcome,
}

impl<'s> Run<'s> {
    /// The run of `scenario` as it stands.
    pub fn new(scenario: &'s Scenario) -> Run<'s> {
        Run {
            scenario,
            start: None,
            plan: scenario.plan,
            companion: scenario.error_estimate,
        }
    }

    /// Without the error estimate `run.error_estimate` asks for (a
    /// measurement of a stretch of the run: its cost, its output).
    pub fn without_error_estimate(mut self) -> Run<'s> {
        self.companion = None;
        self
    }

    /// Starts from `state` at time `t` [s] (the groups follow from `φ(t)`)
    /// instead of the initial conditions.
    pub fn from_state(mut self, t: Real, state: State) -> Run<'s> {
        self.start = Some((t, state));
        self
    }

    /// Ends at `t` [s] instead of the scenario's end.
    pub fn until(mut self, t: Real) -> Run<'s> {
        self.plan.end_time = t;
        self.plan.ends_fully_deployed = false;
        self
    }

    /// Runs, with the run's own record first and then `observers`: each is
    /// started, given every sample and finished, in order; an observer whose
    /// finish fails makes the run's status [`Status::Error`] for those after
    /// it and for the summary. A panic of the simulator ends this run alone
    /// (as [`Termination::Panicked`]). With `run.error_estimate`, a completed
    /// run is integrated again at its companion's setting (observed by its
    /// own record alone) before the observers finish: a stop there makes the
    /// run interrupted.
    pub fn execute(self, observers: &mut [&mut dyn Observer], stop: &AtomicBool) -> RunReport {
        let scenario = self.scenario;
        let mut record = RunRecord::default();
        let started = observers.iter_mut().try_for_each(|o| o.start());
        let companion_start = self.companion.and(self.start.clone());
        let outcome = match started {
            Err(e) => not_run(Termination::ObserverFailed {
                t: self.start.as_ref().map_or(0.0, |(t, _)| *t),
                message: e.to_string(),
            }),
            Ok(()) => simulate(
                scenario,
                scenario.stepping,
                self.start,
                &self.plan,
                &mut record,
                observers,
                stop,
            ),
        };
        let mut end = RunEnd {
            status: outcome.termination.status(),
            message: outcome.termination.message(),
        };
        let estimate = self
            .companion
            .filter(|_| end.status == Status::Completed)
            .map(|companion| {
                let plan = RunPlan {
                    steps: companion.steps,
                    ..self.plan
                };
                let mut companion_record = RunRecord::default();
                let outcome = simulate(
                    scenario,
                    companion.stepping,
                    companion_start,
                    &plan,
                    &mut companion_record,
                    &mut [],
                    stop,
                );
                let estimate = (outcome.termination.status() == Status::Completed)
                    .then(|| ErrorEstimate::of(&record, &companion_record, companion.error_ratio));
                EstimateReport {
                    companion,
                    outcome,
                    estimate,
                }
            });
        if let Some(Termination::Interrupted { t }) =
            estimate.as_ref().map(|e| &e.outcome.termination)
        {
            end = RunEnd {
                status: Status::Interrupted,
                message: format!("interrupted at t = {t:.6} s of the error estimate's run"),
            };
        }
        for observer in observers.iter_mut() {
            if let Err(e) = observer.finish(&end) {
                end = RunEnd {
                    status: Status::Error,
                    message: format!("{e}; the run itself: {}", end.message),
                };
            }
        }
        RunReport {
            summary: Summary::of(
                scenario.model.nodes(),
                &scenario.metrics,
                &record,
                &outcome,
                &end,
                estimate.as_ref(),
            ),
            record,
            outcome,
        }
    }
}

/// Runs `scenario`'s model with `stepping` under `plan` from `start` (the
/// initial conditions if `None`), feeding `record` and then `observers`. A
/// panic ends the run as [`Termination::Panicked`], at the last sample.
fn simulate(
    scenario: &Scenario,
    stepping: Stepping,
    start: Option<(Real, State)>,
    plan: &RunPlan,
    record: &mut RunRecord,
    observers: &mut [&mut dyn Observer],
    stop: &AtomicBool,
) -> Outcome {
    let model = &scenario.model;
    let metrics_node = scenario.metrics.node - 1;
    let simulated = std::panic::catch_unwind(AssertUnwindSafe(|| {
        let simulation = match start {
            Some((t, state)) => Simulation::from_state(model, stepping, t, state, metrics_node),
            None => Simulation::new(model, stepping, metrics_node),
        };
        let mut all = Tee {
            first: &mut *record,
            rest: observers,
        };
        simulation.run(plan, &mut [&mut all], stop)
    }));
    match simulated {
        Ok(outcome) => outcome,
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            let last = record.last;
            Outcome {
                t_end: last.map_or(0.0, |(t, _)| t),
                steps: last.map_or(0, |(_, steps)| steps),
                ..not_run(Termination::Panicked { message })
            }
        }
    }
}

/// The run's record, then the caller's observers, fed with every sample.
struct Tee<'a, 'b> {
    first: &'a mut RunRecord,
    rest: &'a mut [&'b mut dyn Observer],
}

impl Observer for Tee<'_, '_> {
    fn sample(&mut self, sample: &Sample<'_>) -> Result<(), ObserverError> {
        self.first.sample(sample)?;
        self.rest.iter_mut().try_for_each(|o| o.sample(sample))
    }
}

/// The outcome of a run that did not get under way.
fn not_run(termination: Termination) -> Outcome {
    Outcome {
        termination,
        t_end: 0.0,
        steps: 0,
        rejected_steps: 0,
        integrator_steps: 0,
        halvings: 0,
        newton: None,
        descents: 0,
        wall: Duration::ZERO,
        cpu: Duration::ZERO,
        angular_momentum: None,
    }
}
