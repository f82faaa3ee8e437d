//! Numerical stability at the corners of the parameter space: every
//! corner, with each method at its automatic step (the implicit ones
//! adaptive, at the default tolerance), is refused at validation
//! with a message naming the key, or completes with its invariants holding:
//! a finite state at every sample, the angular-momentum account (with a
//! spacecraft) and the exact free-unwinding line (without one).
//!
//! Each run is cut to at most `STEPS` steps of its validated (first) step,
//! so the whole table stays a matter of seconds; validation sees the full run.

use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;
use std::sync::atomic::AtomicBool;

use unspool::batch::Run;
use unspool::integrate::{DescentEvents, MethodKind};
use unspool::math::Real;
use unspool::run::{Observer, ObserverError, RunPlan, Sample, StepPlan, Termination};
use unspool::scenario::ScenarioFile;

mod common;
use common::SPINNING;

/// The frame of a corner: [`SPINNING`], or the same blade without the
/// spacecraft, unwinding in a fixed frame without forces.
#[derive(Clone, Copy)]
enum Frame {
    Spinning,
    Fixed,
}

impl Frame {
    fn scenario(self) -> String {
        match self {
            Frame::Spinning => SPINNING.to_string(),
            Frame::Fixed => SPINNING[..SPINNING.find("[spacecraft]").unwrap()].to_string(),
        }
    }
}

use Frame::{Fixed, Spinning};

const STEPS: u64 = 20_000;

enum Expect {
    Completes,
    /// Refused, the message naming this key.
    Refused(&'static str),
}

struct Corner {
    label: &'static str,
    base: Frame,
    set: &'static [&'static str],
    rk4: Expect,
    /// Both implicit methods (they share their solver and its refusals).
    implicit: Expect,
    /// `integrator.method = "auto"` (sdirk2's refusals, and a fixed step's).
    auto: Expect,
}

use Expect::{Completes, Refused};

const fn both(label: &'static str, base: Frame, set: &'static [&'static str]) -> Corner {
    Corner {
        label,
        base,
        set,
        rk4: Completes,
        implicit: Completes,
        auto: Completes,
    }
}

fn corners() -> Vec<Corner> {
    vec![
        both("soft c = 1e2", Spinning, &["thread.stiffness=1e2"]),
        both("stiff c = 1e10", Spinning, &["thread.stiffness=1e10"]),
        both(
            "stiff c = 1e10, fixed frame",
            Fixed,
            &["thread.stiffness=1e10"],
        ),
        both("undamped d = 0", Spinning, &["thread.damping=0.0"]),
        both("heavily damped d = 10", Spinning, &["thread.damping=10.0"]),
        both("n = 2", Spinning, &["thread.nodes=2"]),
        both("n = 1000", Spinning, &["thread.nodes=1000"]),
        both("n = 1000, fixed frame", Fixed, &["thread.nodes=1000"]),
        // Δφ = L/(r(n − 1)) = 1/(0.1·999) ≈ 0.01 rad: 600 nodes per turn
        both(
            "dphi = 0.01 rad",
            Fixed,
            &[
                "thread.length=1.0",
                "bobbin.radius=0.1",
                "thread.nodes=1000",
            ],
        ),
        // Δφ = 10/(1e-3·10) = 1000 rad: 160 turns between nodes
        both(
            "dphi = 1000 rad",
            Spinning,
            &[
                "thread.length=10.0",
                "bobbin.radius=1e-3",
                "thread.nodes=11",
            ],
        ),
        both("r = 1e-4 m", Spinning, &["bobbin.radius=1e-4"]),
        both("r = 1 m", Spinning, &["bobbin.radius=1.0"]),
        both("rate = 1e-3 rad/s", Spinning, &["bobbin.rate=1e-3"]),
        both("rate = 1e3 rad/s", Spinning, &["bobbin.rate=1e3"]),
        both("rate = 1e3 rad/s, fixed frame", Fixed, &["bobbin.rate=1e3"]),
        both("L = 1 mm", Spinning, &["thread.length=1e-3"]),
        both("L = 1 km", Spinning, &["thread.length=1e3"]),
        both("no tip mass", Spinning, &["thread.tip_mass=0.0"]),
        // 1000 × ρ_L·L
        both("tip 1000 x thread", Spinning, &["thread.tip_mass=3.675"]),
        both("no spin", Spinning, &["spacecraft.spin_rate=0.0"]),
        both("spin 600 rad/s", Spinning, &["spacecraft.spin_rate=600.0"]),
        // r·φ̇ = 10 m/s: Coriolis 2Ω·v = 1200 m/s² against Ω²·L0 = 180 m/s² at the hub
        both(
            "Coriolis-dominated",
            Spinning,
            &["spacecraft.spin_rate=60.0", "bobbin.rate=1e3"],
        ),
        // the chord link starts at 2r·sin(Δφ/2) = 1e-2 m against its rest length
        // l0 = 0.26 m: sdirk2's stage equations have no solution near its guess
        Corner {
            label: "chord boundary",
            base: Fixed,
            set: &["thread.boundary=\"chord\""],
            rk4: Completes,
            implicit: Refused("thread.boundary"),
            auto: Refused("thread.boundary"),
        },
        // c·ulp(L + r) = 0.89 N of round-off in each link force against the
        // blade's 0.43 N of spin tension: the run would integrate noise
        Corner {
            label: "c = 1e15",
            base: Spinning,
            set: &["thread.stiffness=1e15"],
            rk4: Refused("thread.stiffness"),
            implicit: Refused("thread.stiffness"),
            auto: Refused("thread.stiffness"),
        },
        // 2e197 N stretching 1e4 N/m links: positions of 1e194 m cannot resolve r
        Corner {
            label: "a field of 1e200 m/s^2",
            base: Fixed,
            set: &["forces=[{kind = \"gravity\", acceleration = [1e200, 0.0, 0.0]}]"],
            rk4: Refused("forces[0]"),
            implicit: Refused("forces[0]"),
            auto: Refused("forces[0]"),
        },
        // one step of 1 s asked, 1 ms to run: the step is cut to the end
        Corner {
            label: "a step beyond the end time",
            base: Spinning,
            set: &["run.end_time=1e-3", "integrator.step=1.0"],
            rk4: Refused("integrator.step"),
            implicit: Completes,
            auto: Refused("integrator.step"),
        },
        // 1e3 m in 999 links of 1 m at c = 1e10: RK4 needs 3e-7 s steps over the
        // 2.9e4 s of the deployment: 9e13 node-steps, refused; sdirk2 is not bounded by c.
        Corner {
            label: "stiff, long and fine",
            base: Spinning,
            set: &[
                "thread.stiffness=1e10",
                "thread.length=1e3",
                "thread.nodes=1000",
            ],
            rk4: Refused("run.max_node_steps"),
            implicit: Completes,
            auto: Completes,
        },
    ]
}

/// Checks every sample: finite, and the corner's invariant.
#[derive(Clone)]
struct Invariants {
    radius: Real,
    /// Frozen-group overshoot bound of a descending node off the line [m].
    line_tolerance: Real,
    spinning: bool,
    worst_line: Real,
    worst_drift: Real,
    finite: bool,
    samples: usize,
}

impl Observer for Invariants {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        self.samples += 1;
        self.finite &= s.state.first_non_finite().is_none();
        if self.spinning {
            let am = s.diagnostics.spin.unwrap().angular_momentum;
            self.worst_drift = self.worst_drift.max(am.relative_drift().abs());
        } else {
            for p in s.state.pos.iter().take(s.descended) {
                let off = p.y.hypot(p.z - self.radius);
                self.worst_line = self.worst_line.max(off);
            }
        }
        Ok(())
    }
}

/// [`Invariants`] shared with the test.
struct Checked(Rc<RefCell<Invariants>>);

impl Observer for Checked {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        self.0.borrow_mut().sample(s)
    }
}

fn check(corner: &Corner, method: &str, expect: &Expect) -> Result<String, String> {
    let mut set: Vec<String> = corner.set.iter().map(|s| s.to_string()).collect();
    set.push(format!("integrator.method=\"{method}\""));
    let parsed = ScenarioFile::parse(Path::new("corner.toml"), &corner.base.scenario(), &set)
        .and_then(|f| f.expand());
    let scenario = match (parsed, expect) {
        (Err(e), Refused(key)) => {
            let message = e.to_string();
            return if message.contains(key) {
                Ok(format!("refused: {message}"))
            } else {
                Err(format!("refused without naming {key}: {message}"))
            };
        }
        (Err(e), Completes) => return Err(format!("refused: {e}")),
        (Ok(_), Refused(key)) => return Err(format!("accepted, expected a refusal on {key}")),
        (Ok(mut s), Completes) => s.remove(0),
    };
    // RK4: STEPS steps of its auto step, or the whole run; the implicit
    // methods: their adaptive steps over as long (more when their steps grow)
    let step = scenario.plan.step();
    let full = scenario.plan.end_time;
    let end = full.min(STEPS as Real * step);
    let mut scenario = scenario;
    scenario.plan = RunPlan {
        steps: match scenario.plan.steps {
            StepPlan::Fixed { .. } => StepPlan::Fixed {
                step,
                sample_every: (STEPS / 200).max(1),
                off_grid: None,
            },
            adaptive @ StepPlan::Adaptive { .. } => adaptive,
        },
        end_time: end,
        ends_fully_deployed: end == full,
    };
    let model = &scenario.model;
    let r = model.bobbin.radius;
    let overshoot = (model.bobbin.law.max_rate() * step).min(std::f64::consts::PI);
    let invariants = Invariants {
        radius: r,
        // end-of-step groups: a node leaves up to one step past Q on the circle
        // (its distance from the line r(1 − cos δ), δ = φ̇h); exact descents: 0.
        // Plus the rounding of positions of size L over the run.
        line_tolerance: if scenario.stepping.descent_events == DescentEvents::Exact {
            0.0
        } else {
            r * (1.0 - overshoot.cos())
        } + 1e-9 * (model.thread.length + r),
        spinning: model.spacecraft.is_some(),
        worst_line: 0.0,
        worst_drift: 0.0,
        finite: true,
        samples: 0,
    };
    // made again for "auto"'s second run: the run that counts is checked
    let checked = Rc::new(RefCell::new(invariants.clone()));
    let report = Run::new(&scenario).execute_with_sinks(
        &mut [],
        &mut || {
            *checked.borrow_mut() = invariants.clone();
            vec![Box::new(Checked(checked.clone())) as Box<dyn Observer>]
        },
        &AtomicBool::new(false),
    );
    let invariants = checked.borrow().clone();
    let outcome = report.outcome;
    if !matches!(
        outcome.termination,
        Termination::FullyDeployed | Termination::EndTime
    ) {
        return Err(outcome.termination.message());
    }
    if !invariants.finite || invariants.samples < 2 {
        return Err(format!(
            "non-finite samples ({} samples)",
            invariants.samples
        ));
    }
    // H between events: RK4 conserves it to round-off at its stable step
    // (1e-6 bounds it). The implicit methods conserve it to their truncation
    // at the default tolerance: ~1e-6 at most corners, but up to 1.8e-3
    // (sdirk3, Coriolis-dominated; r = 1 m: sdirk2 3.9e-4, sdirk3 1.1e-3,
    // where the ringing after each descent carries H between the body and
    // the thread and the methods damp it: the README's corners); 3e-3
    // bounds that.
    // ("auto": the method it ran)
    let rk4 = report.summary.method_run == MethodKind::Rk4;
    let drift_bound = if rk4 { 1e-6 } else { 3e-3 };
    if invariants.spinning && invariants.worst_drift > drift_bound {
        return Err(format!("H drift {:e}", invariants.worst_drift));
    }
    // The straight free thread carries no tension, and a compressed linear
    // link buckles: the implicit methods' stage residuals (1e-14·L) seed
    // that, so their line holds to 1e-5·r rather than to round-off at a
    // fixed step, and to the accuracy their tolerance asks (the error within
    // 10 times the local tolerance·L) at an adaptive one (2.4e-6 m for sdirk2, 2.0e-5 m
    // for sdirk3 at c = 1e10).
    let line_bound = match scenario.plan.error_scales() {
        _ if rk4 => invariants.line_tolerance,
        Some(scales) => {
            invariants.line_tolerance
                + (1e-5 * r).max(10.0 * scales.local_tolerance * scales.position)
        }
        None => invariants.line_tolerance + 1e-5 * r,
    };
    if !invariants.spinning
        && model.thread.boundary == unspool::model::Boundary::Tangent
        && invariants.worst_line > line_bound
    {
        return Err(format!(
            "off the free-unwinding line by {:e} m (bound {line_bound:e} m)",
            invariants.worst_line
        ));
    }
    Ok(format!(
        "completed ({}) to t = {:.3e} s in {} steps ({} rejected) of {:.2e} s on average, H drift {:.1e}, line {:.1e} m",
        report.summary.method_run,
        outcome.t_end,
        outcome.steps,
        outcome.rejected_steps,
        outcome.t_end / outcome.steps.max(1) as Real,
        invariants.worst_drift,
        invariants.worst_line
    ))
}

#[test]
fn every_corner_completes_with_its_invariants_or_is_refused() {
    let mut failures = Vec::new();
    for corner in corners() {
        for (method, expect) in [
            ("rk4", &corner.rk4),
            ("sdirk2", &corner.implicit),
            ("sdirk3", &corner.implicit),
            ("auto", &corner.auto),
        ] {
            match check(&corner, method, expect) {
                Ok(report) => eprintln!("{:<32} {method:<7} {report}", corner.label),
                Err(why) => failures.push(format!("{} ({method}): {why}", corner.label)),
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_result_past_the_range_of_f64_is_never_completed() {
    // H(0) = J·Ω0 = 1e308 · 6 rad/s overflows while the state (Ω itself,
    // the nodes) stays finite: the run must not end "completed" with an
    // infinite Ω_18 and a NaN drift in its summary
    let set = [
        "spacecraft.inertia=1e308".to_string(),
        "run.end_time=0.05".to_string(),
    ];
    let scenario = common::scenario(SPINNING, &set);
    let report = Run::new(&scenario).execute(&mut [], &AtomicBool::new(false));
    let Termination::NonFiniteResult { column, value } = report.outcome.termination else {
        panic!("ended {:?}", report.outcome.termination)
    };
    assert_eq!(column, "spin_rate_final_eq18");
    assert_eq!(value, Real::INFINITY);
    let summary = report.summary;
    assert_eq!(summary.status, unspool::run::Status::Diverged);
    assert!(
        summary.message.contains("spin_rate_final_eq18 is inf"),
        "{}",
        summary.message
    );
    assert_eq!(summary.spin_rate_final_eq18, None);
    assert_eq!(summary.angmom_drift_max, None);
    // the state itself stayed finite to the end
    assert!(report.outcome.t_end >= 0.05 - 1e-12);
}
