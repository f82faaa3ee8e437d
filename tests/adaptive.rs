//! The implicit methods' orders, their error estimates, and the adaptive
//! steps: the controller, the samples between steps, and the accuracy a
//! tolerance buys against a fine RK4 reference.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use unspool::batch::Run;
use unspool::integrate::tableau::{SDIRK2, SDIRK3, Tableau};
use unspool::integrate::{
    DescentEvents, ErrorNorm, ErrorScales, LOCAL_ERROR_DIVISOR, Method, MethodKind, NewtonSettings,
    Stepper, Stepping,
};
use unspool::math::Real;
use unspool::model::metrics::compare_series;
use unspool::model::stability::StabilityBounds;
use unspool::model::state::{State, StateError};
use unspool::model::{Model, cases};
use unspool::run::estimate::EstimateMethod;
use unspool::run::record::RunRecord;
use unspool::run::{
    Observer, ObserverError, Outcome, RunPlan, Sample, Simulation, Status, StepPlan, Termination,
};
use unspool::scenario::{DEFAULT_TOLERANCE, Scenario, ScenarioFile};

mod common;
use common::{RK4_EXACT, SMALL, SPINNING};

fn implicit(kind: MethodKind, max_iterations: u32) -> Stepping {
    common::implicit(kind, DescentEvents::Exact, max_iterations)
}

/// Runs `model` to `end` [s] under `plan`'s steps with `stepping`, sampling
/// into `observer`.
fn run(
    model: &Model,
    stepping: Stepping,
    steps: StepPlan,
    end: Real,
    observer: &mut dyn Observer,
) -> Outcome {
    let plan = RunPlan {
        steps,
        end_time: end,
        ends_fully_deployed: model.full_deployment_time() == Some(end),
    };
    Simulation::new(model, stepping, 0).run(&plan, &mut [observer], &AtomicBool::new(false))
}

/// The soft heliogyro of the physics checks: 1 m in 6 nodes, c = 1e5 N/m.
fn reduced_heliogyro() -> Model {
    cases::heliogyro(1.0, 6, 1e5, 1e-3)
}

/// A state of `model` at `t0` [s] between descents (from a fine RK4 run).
fn state_at(model: &Model, t0: Real) -> State {
    let h = 0.2 * StabilityBounds::of(model).rk4_step;
    let steps = (t0 / h).ceil() as u64;
    let mut sim = Simulation::new(model, Stepping::REFERENCE, 0);
    for k in 1..=steps {
        sim.step_to(t0 * k as Real / steps as Real).unwrap();
    }
    sim.state().clone()
}

/// The largest node position difference [m] between two states.
fn position_distance(a: &State, b: &State) -> Real {
    a.pos
        .iter()
        .zip(b.pos.iter())
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, Real::max)
}

/// `stepping` advanced over `[t0, t0 + 0.5]` in `steps` fixed steps from `start`.
fn advance(model: &Model, stepping: Stepping, t0: Real, start: &State, steps: u32) -> State {
    let mut sim = Simulation::from_state(model, stepping, t0, start.clone(), 0);
    let descended = sim.descended();
    for k in 1..=steps {
        sim.step_to(t0 + 0.5 * Real::from(k) / Real::from(steps))
            .unwrap();
    }
    assert_eq!(sim.descended(), descended, "no descent in the stretch");
    sim.state().clone()
}

#[test]
fn sdirk3_error_falls_eightfold_per_halving_on_a_smooth_stretch() {
    // Between two descents of a soft heliogyro (1 m in 6 nodes at c = 10
    // N/m, from 1.3 spacings), h = 0.5/2^9 … 0.5/2^11 s, against RK4 with
    // 2^18 steps from the same state: third order once the axial modes are
    // resolved (ω_max·h ≲ 1).
    let model = cases::heliogyro(1.0, 6, 10.0, 1e-3);
    let t0 = 1.3 * model.delta_phi / 3.5;
    let start = state_at(&model, t0);
    let reference = advance(&model, RK4_EXACT, t0, &start, 1 << 18);
    let errors: Vec<Real> = (9..=11)
        .map(|k| {
            position_distance(
                &advance(&model, implicit(MethodKind::Sdirk3, 50), t0, &start, 1 << k),
                &reference,
            )
        })
        .collect();
    eprintln!("sdirk3 position errors {errors:?}");
    for pair in errors.windows(2) {
        let order = (pair[0] / pair[1]).log2();
        assert!(
            (order - 3.0).abs() <= 0.25,
            "observed order {order}: {errors:?}"
        );
    }
}

/// The local error estimate of one step of `tableau`'s method of length `h`
/// from `start` at `t0`, against a unit local tolerance on `L`.
fn estimate(model: &Model, kind: MethodKind, t0: Real, start: &State, h: Real) -> Real {
    let method = Method::Implicit {
        kind,
        newton: NewtonSettings {
            tolerance: 1e-15,
            max_iterations: 50,
        },
    };
    let mut stepper = Stepper::new(&method, start);
    let mut state = start.clone();
    let descended = model.descended_at(model.bobbin.law.kinematics(t0).phi);
    stepper
        .step(model, t0, h, descended, &mut state)
        .expect("the step converges");
    let scales = ErrorScales::of(model, LOCAL_ERROR_DIVISOR, ErrorNorm::Positions);
    stepper.local_error(model, &scales, &state).unwrap()
}

#[test]
fn each_error_estimate_has_the_order_of_its_embedding() {
    // The estimate of a step is O(h^(p̂+1)): 4 (sdirk2) and 8 (sdirk3) times
    // smaller per halving, on a smooth stretch with the axial modes resolved
    // (ω_max·h from 0.26 to 0.07).
    let model = cases::heliogyro(1.0, 6, 10.0, 1e-3);
    let t0 = 1.3 * model.delta_phi / 3.5;
    let start = state_at(&model, t0);
    for (kind, tableau) in [(MethodKind::Sdirk2, &SDIRK2), (MethodKind::Sdirk3, &SDIRK3)] {
        let estimates: Vec<Real> = [1e-3, 5e-4, 2.5e-4]
            .iter()
            .map(|&h| estimate(&model, kind, t0, &start, h))
            .collect();
        eprintln!("{kind}: estimates {estimates:?}");
        let expected = Real::from(tableau.embedded_order + 1);
        for pair in estimates.windows(2) {
            let order = (pair[0] / pair[1]).log2();
            assert!(
                (order - expected).abs() <= 0.3,
                "{kind}: observed order {order}: {estimates:?}"
            );
        }
    }
}

/// Each sample's time, the steps taken by then and the nodes descended.
#[derive(Default)]
struct Steps(Vec<(Real, u64, usize)>);

impl Observer for Steps {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        self.0.push((s.t, s.step, s.descended));
        Ok(())
    }
}

impl Steps {
    /// The mean step [s] between the samples nearest `from` and `to` [s].
    fn mean_step(&self, from: Real, to: Real) -> Real {
        let at = |t: Real| self.0.partition_point(|s| s.0 < t - 1e-9);
        let (a, b) = (&self.0[at(from)], &self.0[at(to)]);
        (b.0 - a.0) / (b.1 - a.1).max(1) as Real
    }
}

fn adaptive(model: &Model, tableau: &Tableau, tolerance: Real, end: Real) -> StepPlan {
    StepPlan::adaptive(
        model,
        tableau.error_order(),
        tolerance,
        ErrorNorm::Positions,
        0.01,
        end,
    )
}

#[test]
fn the_controller_shrinks_steps_at_a_descent_and_grows_them_after() {
    // The paper's blade (5 m in 20 nodes, c = 1e7 N/m): each descent starts
    // a transient (the new boundary link's stretch, the tip's swing), then
    // the unwinding is slow again. Around the first descent (7.52 s) the
    // steps shrink from the slow phase's, then grow back; the samples stay
    // on the interval's multiples exactly.
    let model = cases::heliogyro(5.0, 20, 1e7, 1e-3);
    let end = 12.0;
    let mut steps = Steps::default();
    let outcome = run(
        &model,
        implicit(MethodKind::Sdirk3, 20),
        adaptive(&model, &SDIRK3, 1e-4, end),
        end,
        &mut steps,
    );
    assert_eq!(outcome.termination, Termination::EndTime);
    assert_eq!(outcome.halvings, 0);
    let samples = &steps.0;
    assert_eq!(samples.len(), 1201);
    for (k, &(t, _, _)) in samples.iter().enumerate() {
        assert_eq!(t, k as Real * 0.01, "sample {k}");
    }
    let descent = samples.iter().find(|s| s.2 == 2).expect("a descent").0;
    let (before, just_after, later) = (
        steps.mean_step(descent - 2.5, descent),
        steps.mean_step(descent, descent + 0.1),
        steps.mean_step(descent + 2.0, descent + 4.0),
    );
    eprintln!(
        "{} steps, {} rejected; descent at {descent} s; mean step {before:.3e} s before it, \
         {just_after:.3e} s in the 0.1 s after, {later:.3e} s 2 to 4 s after",
        outcome.steps, outcome.rejected_steps
    );
    assert!(
        before > 2.0 * just_after,
        "{before:e} s, then {just_after:e} s"
    );
    assert!(
        later > 2.0 * just_after,
        "{just_after:e} s, then {later:e} s"
    );
    assert!(
        later > 0.01,
        "steps longer than the sample interval: {later:e} s"
    );
}

#[test]
fn newton_failures_shrink_the_step_instead_of_halving_or_failing() {
    // Two Newton iterations a stage are too few at long steps: the control
    // retries them shorter and the run completes, without halvings.
    let model = reduced_heliogyro();
    let end = 2.0;
    let outcome = run(
        &model,
        implicit(MethodKind::Sdirk2, 2),
        adaptive(&model, &SDIRK2, 1e-4, end),
        end,
        &mut Steps::default(),
    );
    assert_eq!(outcome.termination, Termination::EndTime);
    assert_eq!(outcome.halvings, 0);
    assert!(outcome.rejected_steps > 0);
}

/// `Δυ(t)` RMS error [deg] of `kind` at `tolerance` on `model` against RK4
/// at a fifth of its stability bound, over the whole deployment.
fn dv_error(model: &Model, kind: MethodKind, tableau: &Tableau, tolerance: Real) -> Real {
    let end = model.full_deployment_time().unwrap();
    let h = 0.2 * StabilityBounds::of(model).rk4_step;
    let mut reference = RunRecord::default();
    let outcome = run(
        model,
        RK4_EXACT,
        StepPlan::fixed(h, 0.01),
        end,
        &mut reference,
    );
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    let mut record = RunRecord::default();
    let outcome = run(
        model,
        implicit(kind, 20),
        adaptive(model, tableau, tolerance, end),
        end,
        &mut record,
    );
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    compare_series(&record.dv_deg, &reference.dv_deg).unwrap().0
}

#[test]
fn the_error_falls_with_the_tolerance_and_stays_within_ten_times_it() {
    // The reduced heliogyro over its whole deployment (23 descents): two
    // decades of tolerance take the dv error down by more than one, and the
    // tolerance is the global error asked of the run: dv's RMS error in
    // rad stays within 10 x it.
    let model = reduced_heliogyro();
    for (kind, tableau) in [(MethodKind::Sdirk2, &SDIRK2), (MethodKind::Sdirk3, &SDIRK3)] {
        let mut errors = [0.0; 2];
        for (error, tolerance) in errors.iter_mut().zip([1e-3, 1e-5]) {
            *error = dv_error(&model, kind, tableau, tolerance);
            let ratio = error.to_radians() / tolerance;
            eprintln!(
                "{kind}: dv RMS error {error:e} deg at {tolerance:e}: {ratio:.2} x it in rad"
            );
            assert!(ratio <= 10.0, "{kind}: {error:e} deg at {tolerance:e}");
        }
        let [loose, tight] = errors;
        assert!(loose > 10.0 * tight, "{kind}: {loose:e} vs {tight:e}");
        assert!(tight < 0.01, "{kind}: {tight:e} deg");
    }
}

/// [`SMALL`] (spinning, 0.5 m in 6 nodes, 14.3 s) with `overrides`.
fn small(overrides: &[String]) -> Scenario {
    common::scenario(SMALL, overrides)
}

#[test]
fn each_runs_error_estimate_is_within_three_times_its_error_against_a_fine_reference() {
    // the reference: RK4 with exact descents at a fifth of its stability bound
    let never = AtomicBool::new(false);
    let rk4 = |step: &str| {
        small(&[
            "integrator.method=\"rk4\"".into(),
            "integrator.descent_events=\"exact\"".into(),
            format!("integrator.step={step}"),
        ])
    };
    let h = 0.2 * rk4("\"auto\"").bounds.rk4_step;
    let reference = rk4(&h.to_string());
    let reference = Run::new(&reference).execute(&mut [], &never);
    assert_eq!(reference.summary.status, Status::Completed);
    let spin_ref = reference.summary.spin_rate_final.unwrap();
    let within_3 = |what: &str, estimate: Real, error: Real| {
        eprintln!("  {what}: estimate {estimate:.3e}, error {error:.3e}");
        assert!(
            estimate <= 3.0 * error && error <= 3.0 * estimate,
            "{what}: estimate {estimate:e} against the error {error:e}"
        );
    };
    // adaptive steps (the error carried beside the run, and a companion at
    // a tighter tolerance) and a fixed step (companions at a half and a
    // quarter of the step), each with errors well above the reference's
    for setting in [
        ["sdirk2", "tolerance=1e-2", "auto"],
        ["sdirk3", "tolerance=1e-2", "auto"],
        ["sdirk2", "tolerance=1e-2", "companions"],
        ["sdirk3", "tolerance=1e-2", "companions"],
        ["sdirk2", "step=0.01", "on"],
    ] {
        let scenario = small(&[
            format!("integrator.method=\"{}\"", setting[0]),
            format!("integrator.{}", setting[1]),
            format!("run.error_estimate=\"{}\"", setting[2]),
        ]);
        let companions = !matches!(scenario.error_estimate, Some(EstimateMethod::Carried));
        assert_eq!(companions, setting[2] != "auto", "{setting:?}");
        let report = Run::new(&scenario).execute(&mut [], &never);
        let s = &report.summary;
        assert_eq!(s.status, Status::Completed, "{}", s.message);
        eprintln!("{setting:?}:");
        let (dv_error, _, _) =
            compare_series(&report.record.dv_deg, &reference.record.dv_deg).unwrap();
        within_3("dv RMS [deg]", s.dv_err_est_deg.unwrap(), dv_error);
        within_3(
            "final spin rate [rad/s]",
            s.spin_rate_final_err_est.unwrap(),
            (s.spin_rate_final.unwrap() - spin_ref).abs(),
        );
        // the reference keeps H to round-off: the run's drift is its error,
        // which a carried estimate reports as it is (no forces here)
        assert!(reference.summary.angmom_drift_max.unwrap() < 1e-3 * s.angmom_drift_max.unwrap());
        if companions {
            within_3(
                "angular-momentum drift",
                s.angmom_drift_err_est.unwrap(),
                s.angmom_drift_max.unwrap(),
            );
        } else {
            assert_eq!(s.angmom_drift_err_est, s.angmom_drift_max);
        }
        assert_eq!(s.error_estimate_wall_s.is_some(), companions);
    }
}

#[test]
fn a_fixed_step_estimate_is_not_fooled_by_a_half_step_that_shares_the_runs_error() {
    // a 1 km blade in 3 nodes (c = 1e5 N/m, 3 s): at 2 ms RK4 damps the
    // links' fast mode (omega*h = 1.04), and so does it at 1 ms; the two agree
    // on the final spin rate to about 1e-5 rad/s while both are about 2e-3
    // off the converged answer (RK4 at 2 ms / 64), which a single
    // half-step companion reports 90 times too small
    let never = AtomicBool::new(false);
    let thread = |step: Real, estimate: bool| {
        let set = [
            "thread.length=1000".into(),
            "thread.nodes=3".into(),
            "thread.stiffness=1e5".into(),
            "run.end_time=3".into(),
            "integrator.method=\"rk4\"".into(),
            format!("integrator.step={step}"),
            format!("run.error_estimate={estimate}"),
        ];
        let scenario = common::scenario(SPINNING, &set);
        let report = Run::new(&scenario).execute(&mut [], &never);
        assert_eq!(
            report.summary.status,
            Status::Completed,
            "{}",
            report.summary.message
        );
        report.summary
    };
    let run = thread(2e-3, true);
    let reference = thread(2e-3 / 64.0, false).spin_rate_final.unwrap();
    let error = (run.spin_rate_final.unwrap() - reference).abs();
    let estimate = run.spin_rate_final_err_est.unwrap();
    eprintln!("final spin rate: error {error:.3e} rad/s, estimate {estimate:.3e} rad/s");
    assert!(error > 1e-3, "the scene lost its point: error {error:e}");
    assert!(
        estimate <= 3.0 * error && error <= 3.0 * estimate,
        "estimate {estimate:e} against the error {error:e}"
    );
}

#[test]
fn the_thread_angular_momentum_norm_holds_the_angular_momentum_of_a_heavy_tip() {
    // The paper's blade with a tip of 1000 x the thread's mass: as it moves
    // out the body's spin falls (6 to 6e-4 rad/s over the run) and the tip
    // carries nearly all of H. Held in positions alone, the tip's velocity
    // error is free and H drifts past the local tolerance in 20 s (4.8e-6 there,
    // 2.0e-4 by full deployment); held in the blades' angular momentum too,
    // it stays within it.
    let never = AtomicBool::new(false);
    let drift = |norm: &str| {
        let set = [
            "thread.tip_mass=3.675".to_string(),
            "integrator.method=\"sdirk2\"".to_string(),
            "run.end_time=20.0".to_string(),
            format!("integrator.error_norm=\"{norm}\""),
        ];
        let scenario = ScenarioFile::parse(Path::new("heavy-tip.toml"), SPINNING, &set)
            .and_then(|f| f.expand())
            .unwrap_or_else(|e| panic!("{e}"))
            .remove(0);
        let report = Run::new(&scenario).execute(&mut [], &never);
        let s = &report.summary;
        assert_eq!(s.status, Status::Completed, "{norm}: {}", s.message);
        eprintln!(
            "{norm}: H drift {:e}, {} steps",
            s.angmom_drift_max.unwrap(),
            s.steps
        );
        s.angmom_drift_max.expect("a spinning run has an H drift")
    };
    let (positions, held) = (drift("positions"), drift("thread_angular_momentum"));
    // the local error the default tolerance asks of each step, 1e-6
    let local = DEFAULT_TOLERANCE / LOCAL_ERROR_DIVISOR;
    assert!(held <= local, "held: H drift {held:e} over {local:e}");
    assert!(held < 0.1 * positions, "{held:e} against {positions:e}");
}

#[test]
fn plan_counts_a_short_adaptive_run_by_running_it() {
    // SMALL ends well within a pilot's wall time: its steps are exact
    let never = AtomicBool::new(false);
    let scenario = small(&["integrator.method=\"sdirk2\"".into()]);
    let estimate = unspool::batch::plan::estimate(std::slice::from_ref(&scenario), 1);
    let run = Run::new(&scenario).execute(&mut [], &never);
    assert_eq!(run.summary.status, Status::Completed);
    assert_eq!(estimate.runs[0].piloted, Some(1.0));
    assert_eq!(estimate.runs[0].steps, run.outcome.integrator_steps);
    // with an error estimate, its second run (sdirk3 at a tenth of the
    // tolerance) is counted too, as exactly
    let estimating = small(&[
        "integrator.method=\"sdirk2\"".into(),
        "run.error_estimate=\"companions\"".into(),
    ]);
    let [second] = &estimating.companion_runs()[..] else {
        panic!("one companion")
    };
    assert_eq!(second.stepping.method.kind(), MethodKind::Sdirk3);
    let second = Run::new(second).execute(&mut [], &never);
    assert_eq!(second.summary.status, Status::Completed);
    let estimate = unspool::batch::plan::estimate(std::slice::from_ref(&estimating), 1);
    assert_eq!(
        estimate.runs[0].steps,
        run.outcome.integrator_steps + second.outcome.integrator_steps
    );
}

#[test]
fn plan_warns_of_a_run_its_pilot_saw_fail() {
    // one Newton iteration a stage at a 10 ms fixed step cannot converge at
    // the start: the pilot fails as the run would, and plan says which run
    let never = AtomicBool::new(false);
    let failing = small(&[
        "integrator.method=\"sdirk2\"".into(),
        "integrator.step=0.01".into(),
        "integrator.newton_max_iterations=1".into(),
    ]);
    let run = Run::new(&failing).execute(&mut [], &never);
    assert_eq!(run.summary.status, Status::Diverged);
    let estimate = unspool::batch::plan::estimate(std::slice::from_ref(&failing), 1);
    let id = failing.run_id();
    assert!(
        estimate
            .warnings
            .iter()
            .any(|w| w.contains(&id) && w.contains("diverged")),
        "{:?}",
        estimate.warnings
    );
    // and a run that completes is not warned of
    let fine = small(&[
        "integrator.method=\"sdirk2\"".into(),
        "integrator.step=0.01".into(),
    ]);
    let estimate = unspool::batch::plan::estimate(std::slice::from_ref(&fine), 1);
    assert!(estimate.warnings.is_empty(), "{:?}", estimate.warnings);
}

#[test]
fn plan_names_a_run_whose_newton_iterations_outnumber_rk4s_steps() {
    // the paper's blade (c = 1e7 N/m, n = 20) spinning: on a 1 m bobbin each
    // descent sets the links ringing, the torque on the body rings with
    // them, and sdirk2's steps shrink below RK4's stable step to resolve it,
    // its Newton iterations far outnumbering RK4's steps (extremes' r = 1 m
    // corner); on the paper's 1 cm bobbin they do not
    let blade = |radius: &str, end: &str| {
        let text = format!(
            "[thread]\nlength = 5.0\nlinear_density = 0.000735\ntip_mass = 0.0005\n\
             nodes = 20\nstiffness = 1e7\ndamping = 1e-3\n[bobbin]\nradius = {radius}\n\
             rate = 3.5\n[spacecraft]\ninertia = 0.004\nspin_rate = 6.0\nhub_offset = 0.05\n\
             [integrator]\nmethod = \"sdirk2\"\n[run]\nend_time = {end}\n"
        );
        ScenarioFile::parse(Path::new("blade.toml"), &text, &[])
            .and_then(|f| f.expand())
            .unwrap_or_else(|e| panic!("{e}"))
            .remove(0)
    };
    let rk4_advice = |scenario: &Scenario| {
        let estimate = unspool::batch::plan::estimate(std::slice::from_ref(scenario), 1);
        let id = scenario.run_id();
        estimate
            .warnings
            .iter()
            .find(|w| w.contains(&id) && w.contains("integrator.method = \"rk4\""))
            .cloned()
    };
    // 0.1 s holds the first descent (0.075 s)
    let ringing = blade("1.0", "0.1");
    let advice = rk4_advice(&ringing);
    eprintln!("{advice:?}");
    assert!(advice.is_some(), "no advice for the 1 m bobbin");
    assert_eq!(rk4_advice(&blade("0.01", "1.0")), None);
}

/// The boundary tension [N] at every sample after `after` [s].
struct BoundaryTension {
    after: Real,
    samples: Vec<(Real, Real)>,
}

impl Observer for BoundaryTension {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        if s.t > self.after {
            self.samples.push((s.t, s.diagnostics.boundary_tension));
        }
        Ok(())
    }
}

#[test]
fn samples_between_steps_report_the_tension_of_the_motion() {
    // The fixed-frame thread under 1 g along +X, paid out at a constant
    // 3.5 cm/s, stiff (c = 1e7 N/m), up to before its first descent: the tip
    // hangs from its link, which pulls m_1·g once the vibration the start
    // sets off is damped (sdirk2 removes it in a few steps). The stretch,
    // m_1·g/c = 8e-10 m, is far below what the interpolant between adaptive
    // steps resolves; the samples take the step ends' tensions.
    let text = format!(
        "{}\n[[forces]]\nkind = \"gravity\"\nacceleration = [9.81, 0.0, 0.0]\n",
        common::small_fixed()
    );
    let overrides = [
        "integrator.method=\"sdirk2\"",
        "thread.stiffness=1e7",
        "run.end_time=2.5",
        "output.sample_interval=0.01",
    ]
    .map(String::from);
    let s = ScenarioFile::parse(Path::new("hanging.toml"), &text, &overrides)
        .and_then(|f| f.expand())
        .unwrap_or_else(|e| panic!("{e}"))
        .remove(0);
    let weight = s.model.mass[0] * 9.81;
    let mut tension = BoundaryTension {
        after: 0.5,
        samples: Vec::new(),
    };
    let report = Run::new(&s).execute(&mut [&mut tension], &AtomicBool::new(false));
    assert_eq!(report.summary.status, Status::Completed);
    let worst = tension
        .samples
        .iter()
        .map(|&(_, t)| (t - weight).abs())
        .fold(0.0, Real::max);
    eprintln!(
        "{} samples over {} steps: largest |T - m1 g| = {worst:e} N of {weight:e} N",
        tension.samples.len(),
        report.outcome.steps
    );
    assert!(tension.samples.len() > 150);
    assert!(report.outcome.steps < tension.samples.len() as u64);
    assert!(worst < 1e-6 * weight, "{worst:e}");
}

#[test]
fn newton_converges_after_a_descent_as_between_descents() {
    // The paper's heliogyro at 400 nodes (5 m, c = 1e7 N/m; a descent every
    // 9 steps), sdirk2 at the default tolerance. Between descents a stage
    // converges in about two iterations (2.06 to 2.2 a stage measured at
    // n = 1000); just after one, the new boundary link (from a zero rest
    // length) has no tension of its own at the step's start. With its
    // stiffness at the guess's tension the first step after a descent took
    // 5.7 iterations a stage at n = 1000, and this run 3.07 over all (5 341
    // refactorisations); at the old boundary link's tension 2.65 (2 779).
    let set = [
        "thread.nodes=400".into(),
        "integrator.method=\"sdirk2\"".into(),
        "integrator.step=\"auto\"".into(),
    ];
    let scenario = ScenarioFile::parse(Path::new("paper-400.toml"), SPINNING, &set)
        .and_then(|f| f.expand())
        .unwrap_or_else(|e| panic!("{e}"))
        .remove(0);
    let report = Run::new(&scenario).execute(&mut [], &AtomicBool::new(false));
    assert_eq!(report.summary.status, Status::Completed);
    let newton = report
        .outcome
        .newton
        .expect("an implicit run counts Newton");
    let mean = newton.mean_iterations().unwrap();
    eprintln!(
        "{mean} iterations a stage, {} refactorisations",
        newton.refactorisations
    );
    assert!(mean < 2.85, "{mean} Newton iterations a stage");
}

#[test]
fn the_carried_error_is_the_motions_linearisation() {
    // two runs of the paper's blade (40 nodes, its first 30 s: 8
    // descents) whose spin rates start 1e-3 rad/s apart, at a tolerance
    // whose own errors are far under what that difference grows to: the
    // first, given the difference as its start's error, carries it to the
    // second's motion (measured: the final spin rates 6.837455e-4 rad/s
    // apart, carried 6.837590e-4; dv 2.33e-3 deg RMS apart, the carried
    // error 1.0e-5 deg off, the run's own error at this tolerance)
    let never = AtomicBool::new(false);
    let delta = 1e-3;
    let blade = |spin_rate: Real| {
        common::scenario(
            SPINNING,
            &[
                "thread.nodes=40".into(),
                "integrator.method=\"sdirk2\"".into(),
                "integrator.tolerance=1e-7".into(),
                "run.end_time=30.0".into(),
                format!("spacecraft.spin_rate={spin_rate}"),
            ],
        )
    };
    let record = |scenario: &Scenario, error: Option<Real>| {
        let mut record = RunRecord::default();
        let simulation = Simulation::new(&scenario.model, scenario.stepping, 0);
        let simulation = match error {
            Some(e) => {
                let mut start = StateError::zero(scenario.model.nodes());
                start.scalars = start.scalars.with_spin_rate(e);
                simulation.carrying_error_from(start)
            }
            None => simulation,
        };
        let outcome = simulation.run(&scenario.plan, &mut [&mut record], &never);
        assert_eq!(outcome.termination.status(), Status::Completed);
        record
    };
    let (run, twin) = (blade(6.0), blade(6.0 + delta));
    assert_eq!(run.error_estimate, Some(EstimateMethod::Carried));
    let (run, twin) = (record(&run, Some(-delta)), record(&twin, None));
    let free = run.error_free.as_ref().expect("a carried error");
    let spin = |r: &RunRecord| r.last_spin.unwrap().0;
    let apart = spin(&twin) - spin(&run);
    let carried = free.last_spin_rate.unwrap() - spin(&run);
    eprintln!("final spin rates apart {apart:e} rad/s, carried {carried:e}");
    assert!(apart.abs() > 1e-4, "{apart:e}");
    assert!((carried - apart).abs() < 0.01 * apart.abs());
    let (dv_apart, _, _) = compare_series(&run.dv_deg, &twin.dv_deg).unwrap();
    let (dv_off, _, _) = compare_series(&free.dv_deg, &twin.dv_deg).unwrap();
    eprintln!("dv RMS apart {dv_apart:e} deg, the carried error off by {dv_off:e}");
    assert!(dv_off < 0.02 * dv_apart);
}
