//! The cost of a scenario's right-hand side + method per node per step,
//! measured from the exact free-unwind state at a chosen deployed fraction.
//! `unspool bench` runs it on the paper's heliogyro; `unspool plan`
//! calibrates its estimates with it.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use crate::batch::Run;
use crate::integrate::NewtonStats;
use crate::math::Real;
use crate::model::cases;
use crate::model::state::State;
use crate::run::{Observer, ObserverError, Sample, Status};
use crate::scenario::{Scenario, ScenarioFile};

/// The cost of a node-step [ns]: CPU time of the thread, and wall time;
/// with an implicit method, the Newton counts of the stretch timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cost {
    pub cpu_ns: Real,
    pub wall_ns: Real,
    pub newton: Option<NewtonStats>,
}

/// Where a timed stretch starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// The exact free-unwind state at its time: cheap to make, and all an
    /// explicit method's cost needs (it does not depend on the state).
    FreeUnwind,
    /// The run's own state at that time, integrated there (untimed) with
    /// the scenario's method: what an implicit method's Newton iteration
    /// meets in a run. (From the free-unwind state a spinning thread starts
    /// straight at the initial spin rate, a transient the run never has and
    /// whose extra Newton iterations made sdirk2 look up to 2.4 times
    /// dearer than a run.)
    Trajectory,
}

/// The cost per node per step of `repeats` stretches of `node_steps`
/// node-steps (rounded to whole steps) of `scenario` at its step, each
/// starting at deployed fraction `deployed` (0 ≤ · < 1) from `start`, or
/// for `deployed = 1` ending at the full deployment (the thread fully paid
/// out: every node but the root off the bobbin, when the stretch is shorter
/// than a node's pay-out): the stretch of median CPU time. NaN if a stretch
/// (or the run to its start) does not complete.
pub fn step_cost(
    scenario: &Scenario,
    start: Start,
    deployed: Real,
    node_steps: u64,
    repeats: usize,
) -> Cost {
    let model = &scenario.model;
    let nodes = model.nodes();
    let h = scenario.plan.step();
    let end = model
        .full_deployment_time()
        .unwrap_or(1.0 / model.bobbin.law.max_rate().max(1e-9));
    let steps = (node_steps / nodes as u64).max(1);
    let t0 = if deployed >= 1.0 {
        (((end / h).floor() - steps as Real) * h).max(0.0)
    } else {
        ((deployed * end) / h).floor() * h
    };
    let never = AtomicBool::new(false);
    let failed = Cost {
        cpu_ns: Real::NAN,
        wall_ns: Real::NAN,
        newton: None,
    };
    let start_state = match start {
        Start::FreeUnwind => cases::free_unwind_state(model, t0),
        Start::Trajectory => {
            let mut last = LastState(None);
            let report = Run::new(scenario)
                .without_error_estimate()
                .until(t0)
                .execute(&mut [&mut last], &never);
            match last.0 {
                Some(state) if report.summary.status == Status::Completed => state,
                _ => return failed,
            }
        }
    };
    let mut samples: Vec<Cost> = (0..repeats.max(1))
        .map(|_| {
            let state = start_state.clone();
            let report = Run::new(scenario)
                .without_error_estimate()
                .from_state(t0, state)
                .until(t0 + steps as Real * h)
                .execute(&mut [], &never);
            if report.summary.status != Status::Completed {
                return failed;
            }
            let o = &report.outcome;
            let node_steps = o.steps as Real * nodes as Real;
            Cost {
                cpu_ns: o.cpu.as_secs_f64() * 1e9 / node_steps,
                wall_ns: o.wall.as_secs_f64() * 1e9 / node_steps,
                newton: o.newton,
            }
        })
        .collect();
    samples.sort_by(|a, b| a.cpu_ns.total_cmp(&b.cpu_ns));
    samples[samples.len() / 2]
}

/// Keeps the state of the last sample (a run's end).
struct LastState(Option<State>);

impl Observer for LastState {
    fn sample(&mut self, sample: &Sample<'_>) -> Result<(), ObserverError> {
        match &mut self.0 {
            Some(state) => state.clone_from(sample.state),
            None => self.0 = Some(sample.state.clone()),
        }
        Ok(())
    }
}

/// What `unspool bench` measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchCase {
    /// With the spinning body (the paper's heliogyro), or the same blade in a fixed frame.
    pub spinning: bool,
    /// `None`: RK4 at its auto step; `Some(h)`: sdirk2 (its defaults: exact
    /// descents, the law on the bobbin) at `h` [s].
    pub sdirk2_step: Option<Real>,
}

/// The paper's blade (Table IV.1, c = 1e7 N/m, d = 1e−3 N·s/m) with `nodes`
/// nodes, as `case` asks.
pub fn paper_scenario(case: BenchCase, nodes: usize) -> Scenario {
    let integrator = match case.sdirk2_step {
        None => "method = \"rk4\"\nstep = \"auto\"".to_string(),
        Some(h) => format!("method = \"sdirk2\"\nstep = {h:e}"),
    };
    paper_blade(case.spinning, nodes, &integrator)
}

/// The paper's blade with `nodes` nodes, spinning or in a fixed frame,
/// integrated as the `[integrator]` lines `integrator` say.
fn paper_blade(spinning: bool, nodes: usize, integrator: &str) -> Scenario {
    let spacecraft = if spinning {
        "[spacecraft]\ninertia = 0.004\nspin_rate = 6.0\nhub_offset = 0.05\n"
    } else {
        ""
    };
    let text = format!(
        "name = \"bench\"\n[thread]\nlength = 5.0\nlinear_density = 0.000735\ntip_mass = 0.0005\n\
         nodes = {nodes}\nstiffness = 1e7\ndamping = 1e-3\n[bobbin]\nradius = 0.01\nrate = 3.5\n\
         {spacecraft}[integrator]\n{integrator}\n"
    );
    ScenarioFile::parse(Path::new("bench"), &text, &[])
        .and_then(|f| f.expand())
        .map(|mut runs| runs.remove(0))
        .expect("the benchmark's scenario is valid for any node count >= 2 and step > 0")
}

/// What the whole paper run cost: sdirk2 at the default tolerance, from
/// the start to full deployment, with no outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunCost {
    /// CPU time of the thread per node-step [ns] (every node, on the bobbin too).
    pub cpu_ns: Real,
    /// Steps kept and rejected.
    pub steps: u64,
    pub rejected_steps: u64,
    /// How the run ended.
    pub status: Status,
    pub newton: Option<NewtonStats>,
}

/// [`RunCost`] of the paper's blade with `nodes` nodes (spinning, or in a
/// fixed frame).
pub fn paper_run_cost(spinning: bool, nodes: usize) -> RunCost {
    let scenario = paper_blade(spinning, nodes, "method = \"sdirk2\"\nstep = \"auto\"");
    let report = Run::new(&scenario)
        .without_error_estimate()
        .execute(&mut [], &AtomicBool::new(false));
    let o = &report.outcome;
    RunCost {
        cpu_ns: o.cpu.as_secs_f64() * 1e9 / (o.steps as Real * nodes as Real),
        steps: o.steps,
        rejected_steps: o.rejected_steps,
        status: report.summary.status,
        newton: o.newton,
    }
}

/// The longest stretch `unspool bench` times, as a share of the time to
/// full deployment: each column stays in the regime it names. (Uncapped,
/// sdirk2 at 10 ms on n = 100 timed the default 4e7 node-steps, 4e5 steps
/// or 4 000 s, for every column:
/// the 0 % and 100 % columns were both the whole deployment, 142.9 s, and
/// the 50 % column its second half.)
pub const BENCH_WINDOW: Real = 0.05;

/// [`step_cost`] on [`paper_scenario`]: RK4 from the free-unwind state,
/// sdirk2 on the run's trajectory; at most `node_steps` node-steps, and at
/// most [`BENCH_WINDOW`] of the deployment.
pub fn paper_step_cost(
    case: BenchCase,
    nodes: usize,
    deployed: Real,
    node_steps: u64,
    repeats: usize,
) -> Cost {
    let start = match case.sdirk2_step {
        None => Start::FreeUnwind,
        Some(_) => Start::Trajectory,
    };
    let scenario = paper_scenario(case, nodes);
    let deployment = scenario
        .model
        .full_deployment_time()
        .expect("the paper's bobbin pays the whole thread out");
    let window = ((BENCH_WINDOW * deployment / scenario.plan.step()).floor() as u64).max(1);
    step_cost(
        &scenario,
        start,
        deployed,
        node_steps.min(window * nodes as u64),
        repeats,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_benchmark_scenario_is_the_papers_heliogyro() {
        let paper = cases::paper_heliogyro(20, 1e7, 1e-3);
        let s = paper_scenario(
            BenchCase {
                spinning: true,
                sdirk2_step: None,
            },
            20,
        );
        assert_eq!(s.model.thread, paper.thread);
        assert_eq!(s.model.bobbin, paper.bobbin);
        assert_eq!(s.model.spacecraft, paper.spacecraft);
        let fixed = paper_scenario(
            BenchCase {
                spinning: false,
                sdirk2_step: Some(1e-3),
            },
            20,
        );
        assert!(fixed.model.spacecraft.is_none());
        assert_eq!(fixed.plan.step(), 1e-3);
    }

    #[test]
    fn the_whole_run_deploys_the_papers_blade_with_newtons_counts() {
        let run = paper_run_cost(true, 20);
        assert_eq!(run.status, Status::Completed);
        let newton = run.newton.expect("sdirk2 counts its Newton iterations");
        // at least one iteration a stage, and sdirk2's two stages in each
        // step kept
        assert!(newton.mean_iterations().unwrap() >= 1.0);
        assert!(newton.stages >= 2 * run.steps);
        assert!(run.cpu_ns.is_finite() && run.cpu_ns > 0.0);
    }
}
