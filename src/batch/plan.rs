//! `unspool plan`: what a grid will cost before it runs — steps and
//! node-steps per run, CPU time from a short calibration on this machine,
//! output size, and the wall time on `jobs` workers.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::time::Duration;

use crate::batch::bench::{Start, step_cost};
use crate::batch::{RK4_WORK_MARGIN, Run};
use crate::integrate::{Method, MethodKind};
use crate::math::Real;
use crate::model::cases;
use crate::model::state::State;
use crate::output::atomic::Owner;
use crate::output::tables::{SummaryRecord, write_summary};
use crate::output::{CommitGate, run_sinks};
use crate::run::{Observer, ObserverError, Sample, Status, Termination};
use crate::scenario::{AUTO_IMPLICIT, McapSettings, Scenario};

/// A grid that would run longer than this [s] on the chosen workers is warned
/// about: 12 h, one night.
pub const WALL_LIMIT_S: Real = 12.0 * 3600.0;

/// A grid that would write more than this [bytes] is warned about: 50 GB.
pub const OUTPUT_LIMIT_BYTES: Real = 50e9;

/// The samples of the two short recordings [`output_bytes`] measures.
const RECORDED_SAMPLES: [u64; 2] = [20, 120];

/// The estimate of one run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunEstimate {
    pub run_id: String,
    /// The method expected to run: `integrator.method`, or the one
    /// `"auto"` is foreseen to run from the pilot of its implicit method.
    pub method: MethodKind,
    /// Steps expected: the run's, and its error estimate's run's (and for
    /// `"auto"` foreseen to give way to RK4, its implicit method's before).
    pub steps: u64,
    pub node_steps: u64,
    /// Cost [ns per node-step]: calibrated (RK4) or the pilot's (implicit).
    pub ns_per_node_step: Real,
    /// Implicit methods: the fraction of the simulated time its pilot ran
    /// (1: the whole run, its steps and cost exact); `None` for RK4.
    pub piloted: Option<Real>,
    /// Estimated CPU time [s].
    pub cpu_s: Real,
    /// Estimated output [bytes].
    pub output_bytes: Real,
}

/// The estimate of a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct GridEstimate {
    pub runs: Vec<RunEstimate>,
    pub jobs: usize,
    /// Sum of the runs' CPU time [s].
    pub cpu_s: Real,
    /// Wall time on `jobs` workers, longest runs first [s].
    pub wall_s: Real,
    pub output_bytes: Real,
    /// What exceeds [`WALL_LIMIT_S`] or [`OUTPUT_LIMIT_BYTES`].
    pub warnings: Vec<String>,
}

/// The bytes [B] of every file one run of `scenario` writes, fixed part and
/// per sample: measured on this machine by recording two stretches of its
/// samples (from the exact free-unwind state at half its deployment) with its
/// own sinks, and writing its summary row, into a scratch directory.
fn output_bytes(scenario: &Scenario) -> std::io::Result<(Real, Real)> {
    let scratch = std::env::temp_dir().join(format!("unspool-plan-{}", Owner::this().token));
    let model = &scenario.model;
    let half = 0.5 * scenario.plan.end_time;
    let t0 = (half / scenario.plan.step()).floor() * scenario.plan.step();
    let never = AtomicBool::new(false);
    let mut sizes = Vec::new();
    for samples in RECORDED_SAMPLES {
        let dir = scratch.join(samples.to_string());
        let mut sinks = run_sinks(scenario, "plan", &dir, &CommitGate::open());
        let mut observers: Vec<&mut dyn crate::run::Observer> = sinks
            .iter_mut()
            .map(|s| &mut **s as &mut dyn crate::run::Observer)
            .collect();
        let report = Run::new(scenario)
            .without_error_estimate()
            .from_state(t0, roughened(cases::free_unwind_state(model, t0)))
            .until(t0 + samples as Real * scenario.plan.sample_interval())
            .execute(&mut observers, &never);
        let record = SummaryRecord {
            run_id: "plan".into(),
            scenario: scenario.clone(),
            summary: report.summary,
        };
        write_summary(
            &dir.join("summary.parquet"),
            &[record],
            "",
            &[],
            &CommitGate::open(),
        )
        .map_err(|e| std::io::Error::other(e.to_string()))?;
        sizes.push(bytes_under(&dir)?);
    }
    std::fs::remove_dir_all(&scratch)?;
    let [few, many] = [sizes[0], sizes[1]];
    let per_sample = (many - few) / (RECORDED_SAMPLES[1] - RECORDED_SAMPLES[0]) as Real;
    Ok((few - per_sample * RECORDED_SAMPLES[0] as Real, per_sample))
}

/// `state` with its coordinates' last digits made noisy (a relative 1e-9,
/// from a fixed sequence): an integrated state's low bits are round-off, and
/// compress as little as that, where the exact solution's compress far better.
fn roughened(mut state: State) -> State {
    let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
    for x in state.pos.all_mut().iter_mut().chain(state.vel.all_mut()) {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let unit = (seed >> 11) as Real / (1u64 << 53) as Real - 0.5;
        *x *= 1.0 + 1e-9 * unit;
    }
    state
}

/// The bytes of the files in `dir`.
fn bytes_under(dir: &Path) -> std::io::Result<Real> {
    let mut total = 0.0;
    for entry in std::fs::read_dir(dir)? {
        total += entry?.metadata()?.len() as Real;
    }
    Ok(total)
}

/// Calibrates RK4's cost per node-step once per node count and frame (the
/// cost depends on these, and on the deployed fraction: it is averaged over
/// 10 %, 50 % and 90 %), pilots each implicit run (their cost follows the
/// Newton iterations, which follow the run's state), and measures the bytes
/// per run and per sample once per node count, frame and recording; then
/// estimates every run.
pub fn estimate(scenarios: &[Scenario], jobs: usize) -> GridEstimate {
    // keyed by (nodes, spinning) and (nodes, spinning, MCAP settings, node table)
    type Recorded = Vec<((usize, bool, Option<McapSettings>, bool), (Real, Real))>;
    let mut calibrated: Calibrated = Vec::new();
    let mut recorded: Recorded = Vec::new();
    let implicit = |s: &Scenario| matches!(s.stepping.method, Method::Implicit { .. });
    let budget = (PILOT_GRID_WALL_S
        / scenarios.iter().filter(|s| implicit(s)).count().max(1) as Real)
        .clamp(PILOT_MIN_WALL_S, PILOT_WALL_S);
    let mut pilot_warnings = Vec::new();
    let runs: Vec<RunEstimate> = scenarios
        .iter()
        .map(|s| {
            let mut method = s.stepping.method.kind();
            let (steps, ns, piloted) = if implicit(s) {
                // "auto" piloted as its implicit method alone
                let pilot = match &s.rk4_alternative {
                    Some(_) => piloted(&s.without_method_choice(), budget),
                    None => piloted(s, budget),
                };
                if let Some(failure) = &pilot.failure {
                    pilot_warnings.push(format!("run {}: its pilot {failure}", s.run_id()));
                }
                pilot_warnings.extend(pilot_findings(s, &pilot));
                // adaptive steps as the pilot took them; a fixed implicit
                // step's exactly, their cost from the pilot all the same
                // (Newton's iterations follow the run's own state, which a
                // stretch from the free-unwind state would not)
                let steps = if s.plan.interpolates_samples() {
                    pilot.steps
                } else {
                    fixed_steps(s)
                };
                match gives_way(s, &pilot) {
                    // the implicit run until it spends its budget, then RK4's
                    Some((rk4, spent)) => {
                        method = MethodKind::Rk4;
                        pilot_warnings.push(format!(
                            "run {}: integrator.method = \"auto\" is foreseen to run rk4: its \
                             pilot puts {AUTO_IMPLICIT}'s Newton iterations past {RK4_WORK_MARGIN} \
                             x RK4's steps at {:.0} % of its run, which is then taken again with RK4",
                            s.run_id(),
                            100.0 * spent
                        ));
                        let attempt = (spent * pilot.run_steps).ceil() as u64;
                        let (rk4_steps, rk4_ns) = rk4_cost(&mut calibrated, rk4);
                        let steps = attempt + rk4_steps;
                        let ns = (attempt as Real * pilot.ns + rk4_steps as Real * rk4_ns)
                            / steps.max(1) as Real;
                        (steps, ns, Some(pilot.fraction))
                    }
                    None => (steps, pilot.ns, Some(pilot.fraction)),
                }
            } else {
                let (steps, ns) = rk4_cost(&mut calibrated, s);
                (steps, ns, None)
            };
            let node_steps = steps * s.model.nodes() as u64;
            let samples = (s.plan.end_time / s.plan.sample_interval()).floor() + 2.0;
            let key = (
                s.model.nodes(),
                s.model.spacecraft.is_some(),
                s.mcap,
                s.nodes_table,
            );
            let (fixed, per_sample) = match recorded.iter().find(|(k, _)| *k == key) {
                Some(&(_, bytes)) => bytes,
                None => {
                    let bytes = output_bytes(s).unwrap_or((Real::NAN, Real::NAN));
                    recorded.push((key, bytes));
                    bytes
                }
            };
            RunEstimate {
                run_id: s.run_id(),
                method,
                steps,
                node_steps,
                ns_per_node_step: ns,
                piloted,
                cpu_s: node_steps as Real * ns * 1e-9,
                output_bytes: fixed + samples * per_sample,
            }
        })
        .collect();
    let cpu_s = runs.iter().map(|r| r.cpu_s).sum();
    let output_bytes = runs.iter().map(|r| r.output_bytes).sum();
    let wall_s = longest_first_makespan(runs.iter().map(|r| r.cpu_s).collect(), jobs);
    let mut warnings = pilot_warnings;
    if wall_s > WALL_LIMIT_S {
        warnings.push(format!(
            "the grid would take about {:.1} h on {jobs} worker(s), more than the {:.0} h of a night",
            wall_s / 3600.0,
            WALL_LIMIT_S / 3600.0
        ));
    }
    if output_bytes > OUTPUT_LIMIT_BYTES {
        warnings.push(format!(
            "the grid would write about {:.1} GB, more than {:.0} GB; raise output.sample_interval",
            output_bytes / 1e9,
            OUTPUT_LIMIT_BYTES / 1e9
        ));
    }
    GridEstimate {
        runs,
        jobs,
        cpu_s,
        wall_s,
        output_bytes,
        warnings,
    }
}

/// RK4's cost per node-step calibrated once per node count and frame, in
/// `calibrated`.
type Calibrated = Vec<((usize, bool), Real)>;

/// The steps of an RK4 run of `scenario` (its error estimate's too) and its
/// cost [ns per node-step]: calibrated once per node count and frame (the
/// cost depends on these, and on the deployed fraction: it is averaged over
/// 10 %, 50 % and 90 %), in `calibrated`.
fn rk4_cost(calibrated: &mut Calibrated, scenario: &Scenario) -> (u64, Real) {
    let key = (scenario.model.nodes(), scenario.model.spacecraft.is_some());
    let ns = match calibrated.iter().find(|(k, _)| *k == key) {
        Some(&(_, ns)) => ns,
        None => {
            let ns = [0.1, 0.5, 0.9]
                .iter()
                .map(|&f| step_cost(scenario, Start::FreeUnwind, f, 3_000_000, 1).cpu_ns)
                .sum::<Real>()
                / 3.0;
            calibrated.push((key, ns));
            ns
        }
    };
    (fixed_steps(scenario), ns)
}

/// Where an `integrator.method = "auto"` run is foreseen to give way to
/// RK4: the RK4 scenario, and the fraction of its implicit run (as
/// piloted) it takes before its Newton iterations pass the budget
/// ([`RK4_WORK_MARGIN`] × RK4's steps).
fn gives_way<'s>(scenario: &'s Scenario, pilot: &Piloted) -> Option<(&'s Scenario, Real)> {
    let Some(Ok(rk4)) = &scenario.rk4_alternative else {
        return None;
    };
    let iterations = newton_iterations(scenario, pilot.run_steps, pilot.run_iterations_per_stage?)?;
    let budget = Run::new(scenario).newton_budget()? as Real;
    (iterations > budget).then(|| (&**rk4, budget / iterations))
}

/// The Newton iterations of an implicit run of `steps` at `per_stage`
/// iterations a stage (`None` for RK4).
fn newton_iterations(scenario: &Scenario, steps: Real, per_stage: Real) -> Option<Real> {
    let Method::Implicit { kind, .. } = scenario.stepping.method else {
        return None;
    };
    let stages = Real::from(kind.properties().stages);
    Some(steps * stages * per_stage)
}

/// The steps of a fixed-step run of `scenario`, with run.error_estimate its
/// runs at a half and a quarter of the step too.
fn fixed_steps(scenario: &Scenario) -> u64 {
    std::iter::once(scenario)
        .chain(&scenario.companion_runs())
        .map(|run| run.plan.expected_steps(0.0))
        .sum()
}

/// The wall time [s] the pilots of a grid's implicit runs share...
pub const PILOT_GRID_WALL_S: Real = 60.0;

/// ... each run's pilot (and its error estimate's) stopping after at most
/// this, and at least [`PILOT_MIN_WALL_S`].
pub const PILOT_WALL_S: Real = 2.0;

/// The shortest a pilot is given [s].
pub const PILOT_MIN_WALL_S: Real = 0.1;

/// The steps, the CPU cost [ns per node-step] and the fraction of the
/// simulated time piloted of an implicit run of `scenario`, and of its error
/// estimate's run if it has one: each run from its start for at most
/// `budget` [s] of wall time; whole if it ends within it (then its steps are
/// exact), else its steps and CPU time extrapolated in proportion to the
/// simulated time (the start's transient, with its short steps, makes that
/// an overestimate as a rule: 0.7–2.6 × from the first 10 % on the bundled
/// scenes; where the steps grow denser later, as under sunlight, an
/// underestimate: 0.2–0.5 ×).
fn piloted(scenario: &Scenario, budget: Real) -> Piloted {
    let companions = scenario.companion_runs();
    let pilots: Vec<Pilot> = std::iter::once(scenario)
        .chain(&companions)
        .map(|run| pilot(run, budget))
        .collect();
    let (run_steps, run_iterations_per_stage) = (pilots[0].steps, pilots[0].iterations_per_stage);
    let (mut steps, mut cpu_s, mut fraction) = (0.0, 0.0, 1.0 as Real);
    let mut failure = None;
    let mut density_change: Option<Real> = None;
    for pilot in pilots {
        steps += pilot.steps;
        cpu_s += pilot.cpu_s;
        fraction = fraction.min(pilot.fraction);
        failure = failure.or(pilot.failure);
        // the change furthest from 1, either way
        if let Some(change) = pilot.density_change
            && density_change.is_none_or(|d| change.ln().abs() > d.ln().abs())
        {
            density_change = Some(change);
        }
    }
    let node_steps = steps * scenario.model.nodes() as Real;
    Piloted {
        steps: steps.ceil() as u64,
        ns: cpu_s * 1e9 / node_steps.max(1.0),
        fraction,
        failure,
        density_change,
        run_steps,
        run_iterations_per_stage,
    }
}

/// How far an extrapolated pilot's step density may change within it
/// (either way) before `plan` warns that its extrapolation is uncertain.
const DENSITY_CHANGE_WARNED: Real = 2.0;

/// What `plan` says of an implicit run from its pilot: that RK4 would take
/// less work ([`rk4_would_be_faster`]); and of a pilot it extrapolated,
/// that the steps came at a changing density within it
/// ([`Pilot::density_change`] beyond a factor [`DENSITY_CHANGE_WARNED`]),
/// and, with a dynamic reel, that the run may end before its end time.
/// Measured: spin-deploy-brake at b = 1.5e-5 and a tolerance of 1e-6 was
/// planned at 15 M steps and 70 s for 0.90 M and 4.4 s; its pilot (27 s of
/// the 900 s end time) ran into the whipping phase, 15–45 s, which holds
/// 92 % of the run's steps; the run ended at 255 s with the thread out.
fn pilot_findings(scenario: &Scenario, pilot: &Piloted) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some(warning) = rk4_would_be_faster(
        scenario,
        scenario.plan.end_time,
        pilot.run_steps,
        pilot.run_iterations_per_stage,
    ) {
        warnings.push(warning);
    }
    if pilot.fraction >= 1.0 {
        return warnings;
    }
    let (id, percent) = (scenario.run_id(), 100.0 * pilot.fraction);
    if let Some(change) = pilot.density_change
        && !(1.0 / DENSITY_CHANGE_WARNED..=DENSITY_CHANGE_WARNED).contains(&change)
    {
        warnings.push(format!(
            "run {id}: its pilot took {change:.2} times as many steps per simulated second in \
             the second half of its {percent:.1} % of the run as in the first; its steps and CPU \
             time, extrapolated in proportion to the simulated time, may be off by a factor of that order"
        ));
    }
    if scenario.model.bobbin.law.reel().is_some() {
        warnings.push(format!(
            "run {id}: planned as if it ran to run.end_time = {} s from its pilot's {percent:.1} %; \
             a dynamic reel's run ends sooner if the thread is all out before",
            scenario.plan.end_time
        ));
    }
    warnings
}

/// The advice that an implicit run of `steps` over `span` [s] (as piloted
/// and extrapolated, or as run), at `iterations_per_stage` Newton
/// iterations a stage on average, would be faster with RK4 at its stable
/// step (`step = "auto"`): where its Newton iterations outnumber
/// [`RK4_WORK_MARGIN`] × RK4's steps. An iteration (a right-hand side, a chain solve, its share
/// of the factorisations) costs about an RK4 step or more: `unspool bench`
/// at n = 20, 100 and 400 gives sdirk2 at 10 ms 276–503 ns per node-step,
/// at the heliogyro's 2.6 iterations a stage 52–95 ns an iteration, against
/// RK4's 11–42 ns a step; whole runs on the Coriolis-dominated corner of
/// tests/extremes.rs (n = 20), 1.27 µs an iteration (sdirk2) and 0.96 µs
/// (sdirk3) against 0.74–1.2 µs an RK4 step. Where the implicit method
/// resolves the stiff links' vibration anyway, it has nothing to gain.
/// There sdirk3 at the default tolerance took 41 023 steps and 296 724
/// iterations in 0.29 s (H drift 1.8e-3), RK4 100 500 steps in 0.07–0.12 s
/// (8.0e-7; 6.2e-9 with exact descents); on r = 1 m sdirk2 took 712 760
/// steps in 3.1 s (3.9e-4), RK4 287 161 in 0.21 s (6.7e-10). `None` for an
/// RK4 run, or where the iterations are not that many.
pub fn rk4_would_be_faster(
    scenario: &Scenario,
    span: Real,
    steps: Real,
    iterations_per_stage: Option<Real>,
) -> Option<String> {
    // ("auto" chooses for itself)
    if steps <= 0.0 || scenario.rk4_alternative.is_some() {
        return None;
    }
    let iterations = newton_iterations(scenario, steps, iterations_per_stage.unwrap_or(1.0))?;
    let rk4_step = scenario.bounds.auto_step(scenario.plan.sample_interval());
    let rk4_steps = (span / rk4_step).ceil();
    (iterations > RK4_WORK_MARGIN * rk4_steps).then(|| {
        format!(
            "run {}: its {steps:.0} implicit integrator steps (averaging {:.2e} s) take about \
             {iterations:.0} Newton iterations, more than twice the {rk4_steps:.0} steps RK4 \
             takes at its stable step of {rk4_step:.2e} s, and an iteration costs about an RK4 \
             step or more: integrator.method = \"rk4\" would be faster here",
            scenario.run_id(),
            span / steps,
        )
    })
}

/// What [`piloted`] found of a run.
struct Piloted {
    /// Integrator steps, its error estimate's run's too.
    steps: u64,
    /// CPU cost [ns per node-step].
    ns: Real,
    /// The least fraction of the simulated time a pilot covered.
    fraction: Real,
    /// How a pilot ended when it failed (diverged, the solver, the step
    /// control): the run will end so too.
    failure: Option<String>,
    /// The largest [`Pilot::density_change`] (either way) of its pilots.
    density_change: Option<Real>,
    /// The run's own integrator steps, without its error estimate's run.
    run_steps: Real,
    /// The run's own mean Newton iterations a stage, where it solved one.
    run_iterations_per_stage: Option<Real>,
}

/// One pilot of [`pilot`]: integrator steps and CPU time [s] of the whole
/// run, the fraction of the simulated time it covered, and how it failed.
struct Pilot {
    steps: Real,
    cpu_s: Real,
    fraction: Real,
    failure: Option<String>,
    /// The steps per simulated second in the second half of the piloted
    /// time over those in the first half, from the samples (`None` when
    /// the pilot ran the whole run, or over fewer than two samples).
    density_change: Option<Real>,
    /// Mean Newton iterations a stage (`None` before the first stage).
    iterations_per_stage: Option<Real>,
}

/// The pilot's observer: the steps taken by each sample time.
#[derive(Default)]
struct PilotSteps {
    /// `(t [s], steps)` at each sample.
    samples: Vec<(Real, u64)>,
}

impl Observer for PilotSteps {
    fn sample(&mut self, sample: &Sample<'_>) -> Result<(), ObserverError> {
        self.samples.push((sample.t, sample.step));
        Ok(())
    }
}

impl PilotSteps {
    /// [`Pilot::density_change`] of these samples.
    fn density_change(&self) -> Option<Real> {
        let &(t_end, steps_end) = self.samples.last()?;
        let (t_half, steps_half) = *self.samples.iter().rev().find(|(t, _)| *t <= 0.5 * t_end)?;
        if t_half <= 0.0 || t_half >= t_end || steps_half == 0 {
            return None;
        }
        let first = steps_half as Real / t_half;
        let second = (steps_end - steps_half) as Real / (t_end - t_half);
        Some(second / first)
    }
}

/// The integrator steps and CPU time [s] of `scenario`'s whole run (without
/// an error estimate) from its pilot of at most `budget` [s], the fraction
/// of the simulated time the pilot covered, and how it failed if it did.
fn pilot(scenario: &Scenario, budget: Real) -> Pilot {
    let end = scenario.plan.end_time;
    let stop = AtomicBool::new(false);
    let (done, timer) = std::sync::mpsc::channel::<()>();
    let report = std::thread::scope(|scope| {
        let stop = &stop;
        scope.spawn(move || {
            if timer.recv_timeout(Duration::from_secs_f64(budget)) == Err(RecvTimeoutError::Timeout)
            {
                stop.store(true, Ordering::Relaxed);
            }
        });
        let mut steps = PilotSteps::default();
        let report = Run::new(scenario)
            .without_error_estimate()
            .execute(&mut [&mut steps], stop);
        drop(done);
        (report, steps)
    });
    let (report, steps) = report;
    let o = &report.outcome;
    let failure = match o.termination.status() {
        Status::Completed | Status::Interrupted => None,
        _ => Some(format!(
            "ended {}: {}",
            o.termination.status(),
            o.termination.message()
        )),
    };
    if o.t_end <= 0.0 || o.integrator_steps == 0 {
        // nothing to extrapolate from: the steps counted at the first step
        return Pilot {
            steps: scenario.plan.expected_steps(0.0) as Real,
            cpu_s: Real::NAN,
            fraction: 0.0,
            failure,
            density_change: None,
            iterations_per_stage: None,
        };
    }
    // a run that ended by itself before the end time (a dynamic reel's
    // full deployment, a divergence) took exactly these steps
    let fraction = match o.termination {
        Termination::Interrupted { .. } => o.t_end / end,
        _ => 1.0,
    };
    Pilot {
        steps: o.integrator_steps as Real / fraction,
        cpu_s: o.cpu.as_secs_f64() / fraction,
        fraction,
        failure,
        density_change: (fraction < 1.0).then(|| steps.density_change()).flatten(),
        iterations_per_stage: o.newton.and_then(|n| n.mean_iterations()),
    }
}

/// Wall time of running `costs` [s] on `jobs` workers, each run given to the
/// first free worker in descending order of cost (what the runner does).
fn longest_first_makespan(mut costs: Vec<Real>, jobs: usize) -> Real {
    costs.sort_by(|a, b| b.total_cmp(a));
    let mut workers = vec![0.0 as Real; jobs.max(1)];
    for c in costs {
        let free = workers
            .iter_mut()
            .min_by(|a, b| a.total_cmp(b))
            .expect("at least one worker");
        *free += c;
    }
    workers.into_iter().fold(0.0, Real::max)
}

#[cfg(test)]
mod tests {
    use super::{PilotSteps, longest_first_makespan};

    #[test]
    fn a_pilots_density_change_compares_the_halves_of_its_time() {
        // 10 steps a second to t = 5 s, then 40 a second to t = 10 s
        let samples = (0..=10)
            .map(|k| {
                let t = k as f64;
                let steps = if k <= 5 { 10 * k } else { 50 + 40 * (k - 5) };
                (t, steps as u64)
            })
            .collect();
        let pilot = PilotSteps { samples };
        assert_eq!(pilot.density_change(), Some(4.0));
        // steady steps: no change
        let steady = PilotSteps {
            samples: (0..=7).map(|k| (0.5 * k as f64, 3 * k as u64)).collect(),
        };
        assert_eq!(steady.density_change(), Some(1.0));
        // a single sample past the start cannot be halved
        let short = PilotSteps {
            samples: vec![(0.0, 0), (1.0, 100)],
        };
        assert_eq!(short.density_change(), None);
    }

    #[test]
    fn makespan_of_longest_first() {
        assert_eq!(longest_first_makespan(vec![3.0, 1.0, 1.0, 1.0], 2), 3.0);
        assert_eq!(longest_first_makespan(vec![2.0, 2.0, 2.0], 2), 4.0);
        assert_eq!(longest_first_makespan(vec![5.0, 1.0], 1), 6.0);
    }
}
