//! Scenarios run as a user runs them: one with its observers ([`Run`], the
//! one entry point every caller uses — the sweep, the speed/accuracy study,
//! the cost estimates, the benchmark and the tests), grids of them in
//! parallel with resume and shards ([`sweep`]), the speed/accuracy study
//! ([`tradeoff`]), cost estimates ([`plan`]) and the benchmark ([`bench`]).

pub mod bench;
pub mod directory;
pub mod optimize;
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
use crate::model::metrics::compare_series;
use crate::model::state::State;
use crate::run::estimate::{
    self, Accuracy, Companion, ErrorEstimate, EstimateMethod, EstimateReport, Quantities, Redo,
    RedoPlan,
};
use crate::run::record::{RunRecord, Summary, whip_index};
use crate::run::{
    Observer, ObserverError, Outcome, RunEnd, RunPlan, Sample, Simulation, Status, StepPlan,
    Termination,
};
use crate::scenario::{AUTO_IMPLICIT, Scenario};

/// The most worker threads per core a batch starts (a run is CPU-bound:
/// more only share the cores, and tens of thousands abort the process).
pub const MAX_WORKERS_PER_CORE: usize = 4;

/// The worker threads of a batch: as many as asked, at most
/// [`MAX_WORKERS_PER_CORE`] per core; else one per core.
pub fn workers(requested: Option<NonZeroUsize>) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, NonZeroUsize::get);
    requested.map_or(cores, |r| r.get().min(MAX_WORKERS_PER_CORE * cores))
}

/// Where a grid's outputs go when no directory is given: `out/<name>` in the
/// working directory, `name` the scenario's.
pub fn default_out_dir(scenario: &Scenario) -> std::path::PathBuf {
    std::path::Path::new("out").join(&scenario.name)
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
    /// How it is stepped: the scenario's, with a Newton tolerance under a
    /// redo's tighter local tolerance.
    stepping: Stepping,
    /// How the run's error is estimated (`run.error_estimate`; none when off).
    estimate_method: Option<EstimateMethod>,
}

/// What a run gives back: its summary, the record it was computed from, and
/// how the loop ended.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub summary: Summary,
    pub record: RunRecord,
    pub outcome: Outcome,
    /// Which method `integrator.method = "auto"` ran (`None` for a method named).
    pub choice: Option<MethodChoice>,
}

impl<'s> Run<'s> {
    /// The run of `scenario` as it stands.
    pub fn new(scenario: &'s Scenario) -> Run<'s> {
        Run {
            scenario,
            start: None,
            plan: scenario.plan,
            stepping: scenario.stepping,
            estimate_method: scenario.error_estimate.clone(),
        }
    }

    /// Without the error estimate `run.error_estimate` asks for (a
    /// measurement of a stretch of the run: its cost, its output).
    pub fn without_error_estimate(mut self) -> Run<'s> {
        self.estimate_method = None;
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
    /// run interrupted. With `integrator.method = "auto"`, see
    /// [`execute_with_sinks`](Self::execute_with_sinks).
    pub fn execute(self, observers: &mut [&mut dyn Observer], stop: &AtomicBool) -> RunReport {
        self.execute_with_sinks(observers, &mut Vec::new, stop)
    }

    /// [`execute`](Self::execute), with the observers `sinks()` makes after
    /// `observers`. With `integrator.method = "auto"` the run is first the
    /// implicit method's, under a budget of Newton iterations
    /// ([`RK4_WORK_MARGIN`] × the steps RK4 takes over the run); where it
    /// passes it, the run is taken again from its start with RK4
    /// ([`Scenario::rk4_alternative`]) into new sinks, the first ones dropped
    /// unfinished (they write nothing); `observers` see both, the second from
    /// its start again. The message says which method ran, and the wall and
    /// CPU times are both runs'.
    pub fn execute_with_sinks<'o>(
        self,
        observers: &mut [&mut dyn Observer],
        sinks: &mut dyn FnMut() -> Vec<Box<dyn Observer + 'o>>,
        stop: &AtomicBool,
    ) -> RunReport {
        let budget = self.newton_budget();
        let mut own = sinks();
        let first = self.attempt(budget, observers, &mut own, stop);
        let iterations = first.outcome.newton.map_or(0, |n| n.iterations);
        match (&first.outcome.termination, &self.scenario.rk4_alternative) {
            (&Termination::OverBudget { t, budget, .. }, Some(Ok(rk4))) => {
                drop(own);
                let mut own = sinks();
                let rerun = Run {
                    scenario: rk4,
                    start: self.start.clone(),
                    plan: RunPlan {
                        steps: rk4.plan.steps,
                        ..self.plan
                    },
                    stepping: rk4.stepping,
                    estimate_method: self
                        .estimate_method
                        .as_ref()
                        .and(rk4.error_estimate.clone()),
                };
                let mut second = rerun.attempt(None, observers, &mut own, stop);
                second.outcome.wall += first.outcome.wall;
                second.outcome.cpu += first.outcome.cpu;
                let choice = MethodChoice::Rk4 {
                    t,
                    iterations,
                    budget,
                };
                // a fixed step: no tolerance to miss
                let accuracy = Accuracy::unjudged(None, second.spread(&[]));
                rerun.finish(second, Some(choice), accuracy, observers, &mut own)
            }
            _ => {
                let choice = self.scenario.rk4_alternative.as_ref().map(|rk4| match rk4 {
                    Ok(_) => MethodChoice::Implicit { iterations, budget },
                    Err(refusal) => MethodChoice::Rk4Refused(refusal.clone()),
                });
                let (run, attempt, mut accuracy) =
                    self.held_or_redone(first, observers, &mut own, sinks, stop);
                // a stop during a redo or a probe leaves the run not done:
                // a rerun takes it again (its marker would say it is)
                if let Some(note) = &accuracy.note
                    && stop.load(std::sync::atomic::Ordering::SeqCst)
                {
                    accuracy.note = Some(format!("{note}; interrupted in its redo or probe"));
                    accuracy.status = Status::Interrupted;
                }
                run.finish(attempt, choice, accuracy, observers, &mut own)
            }
        }
    }

    /// The run as it is when its error estimate holds its tolerance (or it
    /// has none to hold); else, with `run.redo`, the run again at a tighter
    /// tolerance ([`estimate::redo_plan`]) into new sinks, the first ones
    /// dropped unfinished once it completes (`observers` see both, the
    /// second from its start again), or a probe of it; the wall and CPU
    /// times all runs'; and the verdict ([`Accuracy::missed`]).
    fn held_or_redone<'o>(
        &self,
        mut first: Attempt,
        observers: &mut [&mut dyn Observer],
        own: &mut Vec<Box<dyn Observer + 'o>>,
        sinks: &mut dyn FnMut() -> Vec<Box<dyn Observer + 'o>>,
        stop: &AtomicBool,
    ) -> (Run<'s>, Attempt, Accuracy) {
        let StepPlan::Adaptive {
            scales,
            error_order,
            ..
        } = self.plan.steps
        else {
            let spread = first.spread(&[]);
            return (self.clone(), first, Accuracy::unjudged(None, spread));
        };
        let asked = scales.tolerance;
        let estimate = first.estimate.as_ref().and_then(EstimateReport::dv_rms_rad);
        let carries = self.carries();
        if carries || self.estimate_method == Some(EstimateMethod::WhenWhipping) {
            let model = &self.scenario.model;
            let whips = whip_index(model, &first.record, &first.outcome).filter(|&w| w > 1.0);
            let missed = estimate.filter(|&e| e > estimate::MISSED_FACTOR * asked);
            let why = match (missed, whips) {
                (Some(e), _) => Some(format!(
                    "the carried error estimate (dv {e:.2e} rad) was over {} x integrator.tolerance",
                    estimate::MISSED_FACTOR
                )),
                (None, Some(w)) => Some(format!(
                    "the blade whips (whip_index {w:.2}){}",
                    if carries {
                        ", where the carried error's linearisation fails"
                    } else {
                        ""
                    }
                )),
                (None, None) => None,
            };
            if let Some(why) = why {
                return self.checked(first, &why, (observers, own, sinks), stop);
            }
        }
        let Some(estimate) = estimate.filter(|&e| e > estimate::MISSED_FACTOR * asked) else {
            let spread = first.spread(&[]);
            return (self.clone(), first, Accuracy::unjudged(Some(asked), spread));
        };
        let missed = |first: &Attempt, redo, earlier: &[Quantities]| {
            Accuracy::missed(asked, estimate, redo, first.spread(earlier))
        };
        // the first run stands, with the verdict `redo` leaves it
        let stands = |first: Attempt, redo, earlier: &[Quantities]| {
            let accuracy = missed(&first, redo, earlier);
            (self.clone(), first, accuracy)
        };
        if !self.scenario.redo {
            return stands(first, Redo::Off, &[]);
        }
        let iterations = first.outcome.newton.map_or(0, |n| n.iterations);
        let budget = Some((estimate::REDO_BUDGET * iterations as Real) as u64);
        let mut earlier = Vec::new();
        let tolerance = match estimate::redo_plan(asked, estimate, error_order) {
            RedoPlan::AtFloor => {
                return stands(first, Redo::AtFloor, &[]);
            }
            RedoPlan::Redo(tolerance) => tolerance,
            RedoPlan::Probe(tolerance) => {
                let (probe, probed) = self.probe(&first, tolerance, budget, stop);
                first.outcome.wall += probe.wall;
                first.outcome.cpu += probe.cpu;
                earlier.extend(probed);
                let Some(slope) = probe.slope else {
                    let redo = Redo::Stopped {
                        tolerance,
                        t: probe.t_end,
                    };
                    return stands(first, redo, &earlier);
                };
                // the slope measured (at most 1) in place of REDO_SLOPE's
                let needed = estimate::needed_tolerance(asked, estimate, slope.min(1.0));
                if slope < estimate::RESOLVED_SLOPE
                    || !estimate::affordable(asked, needed, error_order)
                {
                    let redo = Redo::Probed {
                        tolerance,
                        needed,
                        slope,
                    };
                    return stands(first, redo, &earlier);
                }
                needed
            }
        };
        let redo = self.at_tolerance(tolerance);
        let mut redo_own = sinks();
        let mut second = redo.attempt(budget, observers, &mut redo_own, stop);
        second.outcome.wall += first.outcome.wall;
        second.outcome.cpu += first.outcome.cpu;
        if second.outcome.termination.status() != Status::Completed {
            // the first run stands, its sinks kept; the redo's dropped
            first.outcome.wall = second.outcome.wall;
            first.outcome.cpu = second.outcome.cpu;
            let t = second.outcome.t_end;
            return stands(first, Redo::Stopped { tolerance, t }, &earlier);
        }
        *own = redo_own;
        let redone = Redo::Redone {
            tolerance,
            estimate: second
                .estimate
                .as_ref()
                .and_then(EstimateReport::dv_rms_rad),
        };
        earlier.extend(first.results());
        let accuracy = missed(&second, redone, &earlier);
        (redo, second, accuracy)
    }

    /// The run `first`, whose carried error estimate is not to be taken as
    /// it is, or which has none (`why`: it missed the tolerance, or the
    /// blade whips; [`EstimateMethod::WhenWhipping`]), with its
    /// error estimated again against companions and then held or redone as
    /// they say ([`held_or_redone`](Self::held_or_redone)). The carried
    /// linearisation can fail both ways: on a tip of 1000 times the
    /// thread's mass, whose first 20 s amplify a spin rate's error 400
    /// times, it overflowed to 1e49 rad/s where sdirk3 at a tenth of the
    /// tolerance differs by 0.014 deg in dv; on a soft 20 m blade flopping
    /// from 8 to 172 deg (whip_index 1.33) it said 0.046 deg where RK4
    /// says 0.70 and the companion 0.60.
    fn checked<'o>(
        &self,
        mut first: Attempt,
        why: &str,
        (observers, own, sinks): Sinks<'_, '_, 'o>,
        stop: &AtomicBool,
    ) -> (Run<'s>, Attempt, Accuracy) {
        let sample_interval = self.plan.sample_interval();
        let companions = Companion::of(&self.plan.steps, &self.stepping, sample_interval);
        let report = self.estimate(&companions, &first.record, stop);
        first.outcome.wall += report.wall();
        first.outcome.cpu += report.cpu();
        first.estimate = Some(report);
        let checked = Run {
            estimate_method: Some(EstimateMethod::Companions(companions)),
            ..self.clone()
        };
        let (run, attempt, mut accuracy) =
            checked.held_or_redone(first, observers, own, sinks, stop);
        let again = if self.carries() { "again " } else { "" };
        let note = format!("{why}: estimated {again}against companions");
        accuracy.note = Some(match accuracy.note {
            Some(verdict) => format!("{note}; {verdict}"),
            None => note,
        });
        (run, attempt, accuracy)
    }

    /// A probe of the run whose first attempt is `first` at `tolerance`
    /// [rad] within `budget` Newton iterations: run like a companion,
    /// observed by its record alone; the slope its `Δυ` error falls at,
    /// measured against the first's companion (none when it did not
    /// complete), and its results.
    fn probe(
        &self,
        first: &Attempt,
        tolerance: Real,
        budget: Option<u64>,
        stop: &AtomicBool,
    ) -> (Probe, Option<Quantities>) {
        let probe = self.at_tolerance(tolerance);
        let mut record = RunRecord::default();
        let outcome = simulate(
            self.scenario,
            probe.stepping,
            (self.start.clone(), budget, false),
            &probe.plan,
            &mut record,
            &mut [],
            stop,
        );
        let completed = outcome.termination.status() == Status::Completed;
        let companion = first.estimate.as_ref().and_then(|e| e.records.first());
        let rms = |series: &[(Real, Real)]| {
            companion
                .and_then(|c| compare_series(series, &c.dv_deg))
                .map(|(rms, _, _)| rms)
        };
        let asked = match self.plan.steps {
            StepPlan::Adaptive { scales, .. } => scales.tolerance,
            StepPlan::Fixed { .. } => tolerance,
        };
        let ratio = asked / tolerance;
        let slope = rms(&first.record.dv_deg)
            .zip(rms(&record.dv_deg))
            .filter(|_| completed)
            .map(|(apart, closer)| estimate::slope(apart, closer, ratio));
        let probed =
            completed.then(|| Quantities::of(&record, outcome.t_end, &self.scenario.metrics));
        (
            Probe {
                slope,
                t_end: outcome.t_end,
                wall: outcome.wall,
                cpu: outcome.cpu,
            },
            probed,
        )
    }

    /// This run at the adaptive tolerance `tolerance` [rad], its companions
    /// and Newton tolerance with it.
    fn at_tolerance(&self, tolerance: Real) -> Run<'s> {
        let mut steps = self.plan.steps;
        if let StepPlan::Adaptive { scales, .. } = &mut steps {
            *scales = scales.tighter(scales.tolerance / tolerance);
        }
        let stepping = estimate::newton_under(&steps, self.stepping);
        let sample_interval = self.plan.sample_interval();
        let estimate_method = (self.estimate_method.as_ref())
            .map(|method| method.at(&steps, &stepping, sample_interval));
        Run {
            plan: RunPlan { steps, ..self.plan },
            stepping,
            estimate_method,
            ..self.clone()
        }
    }

    /// Whether the run carries its global error beside it.
    fn carries(&self) -> bool {
        self.estimate_method == Some(EstimateMethod::Carried)
    }

    /// The Newton iterations an `integrator.method = "auto"` run may take:
    /// [`RK4_WORK_MARGIN`] × RK4's steps over the run (`None`: not auto,
    /// or RK4 refused).
    pub fn newton_budget(&self) -> Option<u64> {
        let Some(Ok(rk4)) = &self.scenario.rk4_alternative else {
            return None;
        };
        let t_start = self.start.as_ref().map_or(0.0, |(t, _)| *t);
        let rk4_steps = RunPlan {
            steps: rk4.plan.steps,
            ..self.plan
        }
        .expected_steps(t_start);
        Some((RK4_WORK_MARGIN * rk4_steps as Real) as u64)
    }

    /// The run (and its error estimate's run, if it completed) into `own`
    /// after `observers`, not finished.
    fn attempt(
        &self,
        budget: Option<u64>,
        observers: &mut [&mut dyn Observer],
        own: &mut [Box<dyn Observer + '_>],
        stop: &AtomicBool,
    ) -> Attempt {
        let scenario = self.scenario;
        let mut all: Vec<&mut dyn Observer> = observers
            .iter_mut()
            .map(|o| &mut **o as &mut dyn Observer)
            .chain(own.iter_mut().map(|o| &mut **o as &mut dyn Observer))
            .collect();
        let mut record = RunRecord::default();
        let started = all.iter_mut().try_for_each(|o| o.start());
        let mut outcome = match started {
            Err(e) => not_run(Termination::ObserverFailed {
                t: self.start.as_ref().map_or(0.0, |(t, _)| *t),
                message: e.to_string(),
            }),
            Ok(()) => simulate(
                scenario,
                self.stepping,
                (self.start.clone(), budget, self.carries()),
                &self.plan,
                &mut record,
                &mut all,
                stop,
            ),
        };
        if outcome.termination.status() == Status::Completed
            && let Some((column, value)) = record.non_finite_result(&outcome)
        {
            outcome.termination = Termination::NonFiniteResult { column, value };
        }
        let completed = outcome.termination.status() == Status::Completed;
        let estimate = match &self.estimate_method {
            Some(EstimateMethod::Carried) if completed => {
                EstimateReport::carried(&scenario.model, &record)
            }
            Some(EstimateMethod::Companions(companions)) if completed => {
                Some(self.estimate(companions, &record, stop))
            }
            _ => None,
        };
        let quantities = (outcome.termination.status() == Status::Completed)
            .then(|| Quantities::of(&record, outcome.t_end, &scenario.metrics));
        Attempt {
            record,
            outcome,
            estimate,
            quantities,
        }
    }

    /// The error estimate of a completed run with `record`: its companions
    /// run in turn (observed by their own records alone), up to the first
    /// that does not complete.
    fn estimate(
        &self,
        companions: &[Companion],
        record: &RunRecord,
        stop: &AtomicBool,
    ) -> EstimateReport {
        let mut runs = Vec::new();
        let mut records = Vec::new();
        let mut results = Vec::new();
        for &companion in companions {
            let plan = RunPlan {
                steps: companion.steps,
                ..self.plan
            };
            let mut companion_record = RunRecord::default();
            let outcome = simulate(
                self.scenario,
                companion.stepping,
                (self.start.clone(), None, false),
                &plan,
                &mut companion_record,
                &mut [],
                stop,
            );
            let completed = outcome.termination.status() == Status::Completed;
            let t_end = outcome.t_end;
            runs.push((companion, outcome));
            if !completed {
                return EstimateReport {
                    runs,
                    results,
                    records: records.into_iter().map(|(r, _)| r).collect(),
                    estimate: None,
                };
            }
            results.push(Quantities::of(
                &companion_record,
                t_end,
                &self.scenario.metrics,
            ));
            records.push((companion_record, companion.error_ratio));
        }
        let estimate = ErrorEstimate::of(record, &records);
        EstimateReport {
            runs,
            results,
            records: records.into_iter().map(|(r, _)| r).collect(),
            estimate: Some(estimate),
        }
    }

    /// Finishes the observers of `attempt` (`observers`, then `own`) and
    /// sums it up, saying which method `integrator.method = "auto"` ran.
    fn finish(
        &self,
        attempt: Attempt,
        choice: Option<MethodChoice>,
        accuracy: Accuracy,
        observers: &mut [&mut dyn Observer],
        own: &mut [Box<dyn Observer + '_>],
    ) -> RunReport {
        let scenario = self.scenario;
        let Attempt {
            record,
            outcome,
            estimate,
            ..
        } = attempt;
        let mut end = RunEnd {
            status: outcome.termination.status(),
            message: outcome.termination.message(),
        };
        if end.status == Status::Completed {
            end.status = accuracy.status;
        }
        if let Some(note) = &accuracy.note {
            end.message = format!("{}; {note}", end.message);
        }
        if let Some(Termination::Interrupted { t }) =
            estimate.as_ref().and_then(EstimateReport::last_termination)
        {
            end = RunEnd {
                status: Status::Interrupted,
                message: format!("interrupted at t = {t:.6} s of the error estimate's run"),
            };
        }
        if let Some(choice) = &choice {
            end.message = format!("{}; {choice}", end.message);
        }
        let all = observers
            .iter_mut()
            .map(|o| &mut **o as &mut dyn Observer)
            .chain(own.iter_mut().map(|o| &mut **o as &mut dyn Observer));
        for observer in all {
            if let Err(e) = observer.finish(&end) {
                end = RunEnd {
                    status: Status::Error,
                    message: format!("{e}; the run itself: {}", end.message),
                };
            }
        }
        RunReport {
            summary: Summary::of(
                &scenario.model,
                &scenario.metrics,
                scenario.stepping.method.kind(),
                &record,
                &outcome,
                &end,
                (estimate.as_ref(), &accuracy),
            ),
            record,
            outcome,
            choice,
        }
    }
}

/// The observers of a run: the caller's, the run's own sinks, and how
/// to make new ones for a redo.
type Sinks<'a, 'b, 'o> = (
    &'a mut [&'b mut dyn Observer],
    &'a mut Vec<Box<dyn Observer + 'o>>,
    &'a mut dyn FnMut() -> Vec<Box<dyn Observer + 'o>>,
);

/// What a probe of a run found, and what it cost.
struct Probe {
    /// The slope its `Δυ` error fell at against the tolerance (none when it
    /// did not complete).
    slope: Option<Real>,
    /// Time it reached [s].
    t_end: Real,
    wall: Duration,
    cpu: Duration,
}

/// A run as far as it went, its observers not yet finished.
struct Attempt {
    record: RunRecord,
    outcome: Outcome,
    estimate: Option<EstimateReport>,
    /// Its results, when it reached its end.
    quantities: Option<Quantities>,
}

impl Attempt {
    /// The results of every integration of this attempt that reached its
    /// end: the run's and its companions'.
    fn results(&self) -> Vec<Quantities> {
        let companions = self.estimate.iter().flat_map(|e| e.results.iter().copied());
        self.quantities.into_iter().chain(companions).collect()
    }

    /// The spread of the results of this attempt and of `earlier` ones,
    /// where there are several (with an error estimate: companions, a
    /// redo, a probe).
    fn spread(&self, earlier: &[Quantities]) -> Option<Quantities> {
        self.estimate.as_ref()?;
        let mut all = self.results();
        all.extend_from_slice(earlier);
        (all.len() > 1).then(|| Quantities::spread(&all))
    }
}

/// How many times RK4's steps an implicit run's Newton iterations must
/// number before RK4 is taken to be faster: an iteration (a right-hand
/// side, a chain solve, its share of the factorisations) costs about an
/// RK4 step or more (see [`plan::rk4_would_be_faster`]), and a margin of 2
/// keeps the implicit method where the two are close.
pub const RK4_WORK_MARGIN: Real = 2.0;

/// Which method an `integrator.method = "auto"` run ran, and why.
#[derive(Debug, Clone, PartialEq)]
pub enum MethodChoice {
    /// The implicit method, its `iterations` within `budget`.
    Implicit {
        iterations: u64,
        budget: Option<u64>,
    },
    /// RK4 from the start, the implicit method's `iterations` having
    /// passed `budget` in the step ending at `t` [s].
    Rk4 {
        t: Real,
        iterations: u64,
        budget: u64,
    },
    /// The implicit method, RK4 being refused for the scenario (why).
    Rk4Refused(String),
}

impl std::fmt::Display for MethodChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let auto = "integrator.method = \"auto\" ran";
        let rk4_steps = |budget: u64| (budget as Real / RK4_WORK_MARGIN).round();
        match self {
            MethodChoice::Implicit {
                iterations,
                budget: Some(budget),
            } => write!(
                f,
                "{auto} {AUTO_IMPLICIT}: its {iterations} Newton iterations stayed within \
                 {RK4_WORK_MARGIN} x the {} steps of rk4",
                rk4_steps(*budget)
            ),
            MethodChoice::Implicit { budget: None, .. } => write!(f, "{auto} {AUTO_IMPLICIT}"),
            MethodChoice::Rk4 {
                t,
                iterations,
                budget,
            } => write!(
                f,
                "{auto} rk4 from the start: {AUTO_IMPLICIT}'s {iterations} Newton iterations \
                 passed {RK4_WORK_MARGIN} x the {} steps of rk4 at t = {t:.6} s",
                rk4_steps(*budget)
            ),
            MethodChoice::Rk4Refused(why) => {
                write!(f, "{auto} {AUTO_IMPLICIT}, rk4 being refused: {why}")
            }
        }
    }
}

/// Runs `scenario`'s model with `stepping` under `plan` from `start` (the
/// initial conditions if `None`) within `newton_budget` (if any), carrying
/// its global error beside it if `carry`, feeding `record` and then
/// `observers`. A
/// panic ends the run as [`Termination::Panicked`], at the last sample.
fn simulate(
    scenario: &Scenario,
    stepping: Stepping,
    (start, newton_budget, carry): (Option<(Real, State)>, Option<u64>, bool),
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
        }
        .with_newton_budget(newton_budget);
        let simulation = if carry {
            simulation.carrying_error()
        } else {
            simulation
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
