//! `integrator.method = "auto"`: sdirk2 under a budget of Newton iterations
//! (twice RK4's steps over the run), run again from the start with RK4
//! where it passes it. The run that results is the chosen method's own,
//! bitwise; the fast corners of tests/extremes.rs hold H to RK4's 1e-6.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use unspool::batch::{MethodChoice, RK4_WORK_MARGIN, Run, RunReport};
use unspool::integrate::MethodKind;
use unspool::math::Real;
use unspool::run::{Observer, ObserverError, RunEnd, Sample, Status};
use unspool::scenario::{Scenario, ScenarioFile};

mod common;
use common::{SMALL, coriolis};

fn scenario(text: &str, set: &[&str]) -> Scenario {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    ScenarioFile::parse(Path::new("auto.toml"), text, &set)
        .and_then(|f| f.expand())
        .expect("a valid scenario")
        .remove(0)
}

/// What the sinks of a run saw: each sink made, whether it was finished.
#[derive(Default)]
struct Made {
    sinks: Vec<(usize, bool)>,
}

/// A sink counting its samples into [`Made`].
struct Sink {
    made: Arc<Mutex<Made>>,
    index: usize,
}

impl Observer for Sink {
    fn sample(&mut self, _: &Sample<'_>) -> Result<(), ObserverError> {
        self.made.lock().unwrap().sinks[self.index].0 += 1;
        Ok(())
    }
    fn finish(&mut self, _: &RunEnd) -> Result<(), ObserverError> {
        self.made.lock().unwrap().sinks[self.index].1 = true;
        Ok(())
    }
}

/// Runs `s` with a [`Sink`] made for each of its attempts.
fn run_with_sinks(s: &Scenario) -> (RunReport, Made) {
    let made = Arc::new(Mutex::new(Made::default()));
    let report = Run::new(s).execute_with_sinks(
        &mut [],
        &mut || {
            let mut m = made.lock().unwrap();
            m.sinks.push((0, false));
            vec![Box::new(Sink {
                made: made.clone(),
                index: m.sinks.len() - 1,
            }) as Box<dyn Observer>]
        },
        &AtomicBool::new(false),
    );
    let made = std::mem::take(&mut *made.lock().unwrap());
    (report, made)
}

/// Asserts that `report`'s run completed, integrated by `method`.
fn completed_with(report: &RunReport, method: MethodKind) {
    let summary = &report.summary;
    assert_eq!(summary.status, Status::Completed, "{}", summary.message);
    assert_eq!(summary.method_run, method, "{}", summary.message);
}

/// The physics of two runs' summaries, which must agree bitwise.
fn physics(r: &RunReport) -> Vec<Option<Real>> {
    let s = &r.summary;
    vec![
        Some(s.t_end),
        Some(s.steps as Real),
        Some(s.integrator_steps as Real),
        s.spin_rate_final,
        s.angmom_drift_max,
        s.angmom_event_jumps,
        s.dv_final_deg,
        s.dv_max_deg,
        Some(s.max_offline_max),
    ]
}

#[test]
fn auto_gives_way_to_rk4_where_sdirk2_works_harder_and_then_is_rk4s_run() {
    let auto = scenario(&coriolis(), &["integrator.method=\"auto\""]);
    let rk4 = auto
        .rk4_alternative
        .clone()
        .expect("auto has an alternative")
        .expect("RK4 is accepted here");
    let (report, made) = run_with_sinks(&auto);
    completed_with(&report, MethodKind::Rk4);
    let Some(MethodChoice::Rk4 {
        iterations, budget, ..
    }) = report.choice
    else {
        panic!("auto ran {:?}", report.choice);
    };
    // the budget is RK4's steps over the run, twice; sdirk2 spent it
    let alone = Run::new(&rk4).execute(&mut [], &AtomicBool::new(false));
    assert_eq!(
        budget,
        (RK4_WORK_MARGIN * alone.summary.steps as Real) as u64
    );
    assert!(iterations > budget);
    // two sinks: the first dropped unfinished after some samples, the
    // second given RK4's run whole
    assert_eq!(made.sinks.len(), 2);
    assert!(made.sinks[0].0 > 0 && !made.sinks[0].1);
    assert!(made.sinks[1].1);
    // RK4's own run, bitwise, with the same descent events and bobbin nodes
    assert_eq!(rk4.stepping.descent_events, auto.stepping.descent_events);
    assert_eq!(rk4.stepping.bobbin_nodes, auto.stepping.bobbin_nodes);
    assert_eq!(physics(&report), physics(&alone));
    // H to RK4's accuracy, where sdirk2 alone drifts by 2.5e-4
    let drift = report.summary.angmom_drift_max.unwrap();
    assert!(drift <= 1e-6, "H drift {drift:e}");
    assert!(
        report.summary.message.contains("ran rk4"),
        "{}",
        report.summary.message
    );
}

#[test]
fn auto_keeps_sdirk2_where_rk4_would_take_more_steps_than_its_iterations() {
    // the small scene at c = 1e8: RK4's stable step is 1e-6 s
    let set = ["thread.stiffness=1e8"];
    let auto = scenario(SMALL, &[&set[..], &["integrator.method=\"auto\""]].concat());
    let sdirk2 = scenario(
        SMALL,
        &[&set[..], &["integrator.method=\"sdirk2\""]].concat(),
    );
    let (report, made) = run_with_sinks(&auto);
    completed_with(&report, MethodKind::Sdirk2);
    let Some(MethodChoice::Implicit {
        iterations,
        budget: Some(budget),
    }) = report.choice
    else {
        panic!("auto ran {:?}", report.choice);
    };
    assert!(iterations <= budget);
    assert_eq!(made.sinks.len(), 1);
    assert!(made.sinks[0].1);
    let alone = Run::new(&sdirk2).execute(&mut [], &AtomicBool::new(false));
    assert_eq!(physics(&report), physics(&alone));
    assert_eq!(alone.outcome.newton.map(|n| n.iterations), Some(iterations));
}

#[test]
fn auto_refuses_a_fixed_step_and_says_why_rk4_is_refused() {
    let fixed = ScenarioFile::parse(
        Path::new("auto.toml"),
        &coriolis(),
        &[
            "integrator.method=\"auto\"".into(),
            "integrator.step=1e-4".into(),
        ],
    )
    .and_then(|f| f.expand());
    let message = fixed.expect_err("a fixed step is refused").to_string();
    assert!(message.contains("integrator.step"), "{message}");
    // RK4 on a 1 km blade in 1000 nodes at c = 1e10: 9e13 node-steps, past
    // run.max_node_steps; auto then runs sdirk2 whatever its work
    let long = scenario(
        &coriolis(),
        &[
            "thread.stiffness=1e10",
            "thread.length=1e3",
            "thread.nodes=1000",
            "bobbin.rate=3.5",
            "integrator.method=\"auto\"",
        ],
    );
    match &long.rk4_alternative {
        Some(Err(why)) => assert!(why.contains("run.max_node_steps"), "{why}"),
        other => panic!(
            "expected RK4 refused, got {:?}",
            other.as_ref().map(|r| r.is_ok())
        ),
    }
    assert_eq!(long.stepping.method.kind(), MethodKind::Sdirk2);
}

#[test]
fn plan_foresees_which_method_auto_runs_and_its_steps_within_twice() {
    // the Coriolis corner (its pilot runs it whole) and the stiff small scene
    for (text, set, ran) in [
        (
            coriolis(),
            vec!["integrator.method=\"auto\""],
            MethodKind::Rk4,
        ),
        (
            SMALL.to_string(),
            vec!["thread.stiffness=1e8", "integrator.method=\"auto\""],
            MethodKind::Sdirk2,
        ),
    ] {
        let s = scenario(&text, &set);
        let estimate = unspool::batch::plan::estimate(std::slice::from_ref(&s), 1);
        let planned = &estimate.runs[0];
        assert_eq!(planned.method, ran);
        // the steps of both attempts where auto gives way
        let report = Run::new(&s).execute(&mut [], &AtomicBool::new(false));
        assert_eq!(report.summary.method_run, ran);
        let attempt = match report.choice {
            Some(MethodChoice::Rk4 {
                iterations, budget, ..
            }) => {
                // the first attempt's steps: its iterations over theirs per step
                let alone =
                    Run::new(&s.without_method_choice()).execute(&mut [], &AtomicBool::new(false));
                let per_step = alone.outcome.newton.unwrap().iterations as Real
                    / alone.summary.integrator_steps as Real;
                assert!(iterations > budget);
                iterations as Real / per_step
            }
            _ => 0.0,
        };
        let taken = report.summary.integrator_steps as Real + attempt;
        let ratio = planned.steps as Real / taken;
        assert!(
            (0.5..=2.0).contains(&ratio),
            "planned {} steps for {taken}",
            planned.steps
        );
    }
}
