//! A reel driven by its own dynamics (`bobbin.law = "dynamic"`), with known
//! answers: an Atwood reel (a free reel, a heavy tip under gravity along
//! the thread) and the same reel against a brake `−b·φ̇`, in closed form.
//!
//! With a taut thread along `+X` every node moves at the pay-out speed
//! `v = r·φ̇` (the free ones along X, the wound ones on the circle), so the
//! kinetic energy is `(M + m_th + I/r²)·v²/2` and the power of gravity
//! `(M + m_free)·g·v`: `a = (M + m_free)·g/(M + m_th + I/r²)` (minus the
//! brake's `b·v/r²`), the thread's own mass `m_free` (the descended nodes')
//! between the tip node's and the whole thread's `m_th`.
//!
//! Each answer is asked of RK4 (the reference, groups at the end of each
//! step) and of the implicit methods at their default tolerance (the reel's
//! `φ̈` a bordered unknown, exact descents located on the step's interpolant).

use std::path::Path;
use std::sync::atomic::AtomicBool;

use unspool::batch::Run;
use unspool::math::Real;
use unspool::run::{Observer, ObserverError, Sample, Status};
use unspool::scenario::{Scenario, ScenarioFile};

/// The methods each answer is asked of.
const METHODS: [&str; 3] = [
    "integrator.method=\"rk4\"",
    "integrator.method=\"sdirk2\"",
    "integrator.method=\"sdirk3\"",
];

/// A reel of inertia 5e-6 kg·m² (`I/r² = 0.05` kg, the tip's mass) with
/// 1 m of light thread (1e-4 kg) and a 50 g tip, gravity 9.81 m/s² along
/// `+X`, starting at rest.
const ATWOOD: &str = r#"
name = "atwood"
[thread]
length = 1.0
linear_density = 1e-4
tip_mass = 0.05
nodes = 11
stiffness = 1e5
damping = 0.0
[bobbin]
radius = 0.01
law = "dynamic"
inertia = 5e-6
[integrator]
method = "rk4"
[[forces]]
kind = "gravity"
acceleration = [9.81, 0.0, 0.0]
[run]
end_time = 0.5
[output]
sample_interval = 0.01
"#;

const G: Real = 9.81;
const TIP: Real = 0.05;
const THREAD: Real = 1e-4;
const RADIUS: Real = 0.01;

fn scenario(text: &str, overrides: &[&str]) -> Result<Scenario, String> {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    ScenarioFile::parse(Path::new("reel.toml"), text, &overrides)
        .and_then(|f| f.expand())
        .map(|mut s| s.remove(0))
        .map_err(|e| e.to_string())
}

/// The paid-out length `s(t)` [m] (from the sampled `φ`) at every sample.
#[derive(Default)]
struct PaidOut(Vec<(Real, Real)>);

impl Observer for PaidOut {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        self.0.push((s.t, RADIUS * s.phi));
        Ok(())
    }
}

fn paid_out(s: &Scenario) -> PaidOut {
    let mut p = PaidOut::default();
    let report = Run::new(s).execute(&mut [&mut p], &AtomicBool::new(false));
    assert_eq!(
        report.summary.status,
        Status::Completed,
        "{}",
        report.summary.message
    );
    p
}

/// `s(t)` [m] of the one-dimensional motion with the thread's mass where it
/// is: `(M + m_th + I/r²)·s̈ = m_free(s)·g − b·ṡ/r²`, `m_free` the masses of
/// the nodes paid out (node `i`, 0-based, off once `s ≥ i·l0`), by RK4 at
/// 1 µs (the jumps of `m_free` cost O(1 µs) each), at the times `at`.
fn one_dimensional(s: &Scenario, b: Real, at: &[Real]) -> Vec<Real> {
    let m = &s.model;
    let effective = masses(s).0;
    let free = |x: Real| -> Real {
        (0..m.nodes())
            .filter(|&i| x >= i as Real * m.l0)
            .map(|i| m.mass[i])
            .sum()
    };
    let accel = |x: Real, v: Real| (free(x) * G - b * v / (RADIUS * RADIUS)) / effective;
    let dt = 1e-6;
    let (mut t, mut x, mut v) = (0.0, 0.0, 0.0);
    at.iter()
        .map(|&end| {
            while t < end - 0.5 * dt {
                let (k1x, k1v) = (v, accel(x, v));
                let (k2x, k2v) = (
                    v + 0.5 * dt * k1v,
                    accel(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v),
                );
                let (k3x, k3v) = (
                    v + 0.5 * dt * k2v,
                    accel(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v),
                );
                let (k4x, k4v) = (v + dt * k3v, accel(x + dt * k3x, v + dt * k3v));
                x += dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
                v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
                t += dt;
            }
            x
        })
        .collect()
}

/// The most the elastic thread can move the reel off the rigid motion [m]:
/// its whole stretch under the tip's weight, `(n − 1)·M·g/c` (4.9e-5 m; the
/// reel trails the rigid motion by about `M/(M + I/r²)` of the stretch of
/// the links paid out).
fn stretch(s: &Scenario) -> Real {
    let m = &s.model;
    (m.nodes() - 1) as Real * TIP * G / m.thread.stiffness
}

/// The effective mass `M + m_th + I/r²` [kg] and the tip node's mass [kg]
/// (the tip with half a segment).
fn masses(s: &Scenario) -> (Real, Real) {
    let inertia = s.model.bobbin.law.reel().unwrap().inertia;
    (TIP + THREAD + inertia / (RADIUS * RADIUS), s.model.mass[0])
}

/// Runs `s` (brake `b` [N·m·s]) and checks its `s(t)` within the thread's
/// stretch of the closed-form band `band(t)` (the thread's mass all at the
/// tip or all free) and of the one-dimensional motion; returns the samples.
fn checked(s: &Scenario, b: Real, band: impl Fn(Real) -> (Real, Real)) -> PaidOut {
    let bound = stretch(s);
    let p = paid_out(s);
    for &(t, s) in p.0.iter().skip(1) {
        let (lo, hi) = band(t);
        assert!(
            s > lo - bound && s < hi + bound,
            "t = {t}: s = {s} outside [{lo}, {hi}] ± {bound:e}"
        );
    }
    let times: Vec<Real> = p.0.iter().map(|&(t, _)| t).collect();
    let exact = one_dimensional(s, b, &times);
    let worst =
        p.0.iter()
            .zip(&exact)
            .map(|(&(_, s), e)| (s - e).abs())
            .fold(0.0, Real::max);
    eprintln!(
        "{}, b = {b}: largest |s - s_1d| = {worst:e} m, bound {bound:e} m",
        s.stepping.method.kind()
    );
    assert!(worst < bound, "{worst:e}");
    p
}

#[test]
fn an_atwood_reel_pays_out_at_its_closed_form_acceleration() {
    // as heavy as the tip, and 1e-6 of that: lighter than the wound thread,
    // the tip then nearly falls freely, a = g·(M + m_free)/(M + m_th)
    for method in METHODS {
        for inertia in ["5e-6", "5e-12"] {
            atwood(&scenario(ATWOOD, &[method, &format!("bobbin.inertia={inertia}")]).unwrap());
        }
    }
}

fn atwood(s: &Scenario) {
    let (effective, tip_node) = masses(s);
    let (a_lo, a_hi) = (tip_node * G / effective, (TIP + THREAD) * G / effective);
    let p = checked(s, 0.0, |t| (0.5 * a_lo * t * t, 0.5 * a_hi * t * t));
    let &(t, s_end) = p.0.last().unwrap();
    eprintln!(
        "atwood: s({t}) = {s_end:.9} m, closed form {:.9} .. {:.9}",
        0.5 * a_lo * t * t,
        0.5 * a_hi * t * t
    );
}

#[test]
fn a_braked_reel_approaches_its_terminal_speed() {
    // b = 1e-4 N·m·s: v∞ = M·g·r²/b = 0.49 m/s, time constant
    // (M + m_th + I/r²)·r²/b = 0.1 s; s(t) = v∞·(t − τ·(1 − e^(−t/τ)))
    let b = 1e-4;
    let text = ATWOOD.replace(
        "inertia = 5e-6",
        "inertia = 5e-6\ntorque = \"-b*phi_dot\"\n[constants]\nb = 1e-4",
    );
    for method in METHODS {
        brake(&scenario(&text, &[method]).unwrap(), b);
    }
}

fn brake(s: &Scenario, b: Real) {
    let (effective, tip_node) = masses(s);
    let tau = effective * RADIUS * RADIUS / b;
    let closed = |weight: Real, t: Real| {
        let terminal = weight * G * RADIUS * RADIUS / b;
        terminal * (t - tau * (1.0 - (-t / tau).exp()))
    };
    let p = checked(s, b, |t| (closed(tip_node, t), closed(TIP + THREAD, t)));
    let &(t, s_end) = p.0.last().unwrap();
    eprintln!(
        "brake: s(0.5) = {s_end:.9} m, closed form {:.9} .. {:.9}",
        closed(tip_node, t),
        closed(TIP + THREAD, t)
    );
}

#[test]
fn a_reel_is_refused_where_its_dynamics_are_not_modelled() {
    let refused = |sets: &[&str], key: &str, why: &str| {
        let e = scenario(ATWOOD, sets).unwrap_err();
        assert!(e.contains(key) && e.contains(why), "{sets:?}: {e}");
    };
    refused(&["bobbin.inertia=0.0"], "bobbin.inertia", "");
    refused(&["bobbin.inertia=-1e-6"], "bobbin.inertia", "");
    refused(
        &["bobbin.torque=\"-k*phi_dot\""],
        "bobbin.torque",
        "unknown name `k`",
    );
    refused(&["thread.boundary=\"chord\""], "thread.boundary", "tangent");
    // the run's end is not known before it: an end time is required
    let no_end = ATWOOD.replace("end_time = 0.5", "");
    let e = scenario(&no_end, &[]).unwrap_err();
    assert!(e.contains("run.end_time"), "{e}");
    // a reel's keys under a prescribed law say so
    let e = scenario(ATWOOD, &["bobbin.law=\"constant\"", "bobbin.rate=1.0"]).unwrap_err();
    assert!(e.contains("bobbin.inertia"), "{e}");
}

#[test]
fn a_reel_turned_back_past_its_boundary_node_is_not_a_completed_run() {
    // a motor winding the thread back on (-2e-3 N·m): at rest at t = 0,
    // before the tip's weight stretches the link, nothing holds it, and the
    // reel turns back past the tip's descent angle (the boundary link's
    // rest length would go negative)
    let s = scenario(ATWOOD, &["bobbin.torque=\"-2e-3\""]).unwrap();
    let report = Run::new(&s).execute(&mut [], &AtomicBool::new(false));
    assert_eq!(report.summary.status, Status::Diverged);
    assert!(
        report.summary.message.contains("turned back"),
        "{}",
        report.summary.message
    );
    assert!(report.summary.spin_rate_final.is_none() && report.summary.dv_mean_deg.is_none());
}

#[test]
fn a_reel_whose_torque_goes_non_finite_is_a_diverged_run_not_a_completed_one() {
    // sqrt(0.05 - t) is NaN past t = 0.05 s: the reel's event search took
    // the NaN angle for a time, and the adaptive run ended "completed" at
    // t = NaN (RK4 and fixed steps said "diverged")
    let s = scenario(
        ATWOOD,
        &[
            "integrator.method=\"sdirk2\"",
            "bobbin.torque=\"sqrt(0.05 - t)\"",
        ],
    )
    .unwrap();
    let report = Run::new(&s).execute(&mut [], &AtomicBool::new(false));
    let summary = &report.summary;
    assert_eq!(summary.status, Status::Diverged, "{}", summary.message);
    assert!(
        summary.t_end.is_finite() && summary.t_end > 0.05 && summary.t_end < 0.06,
        "ended at t = {}: {}",
        summary.t_end,
        summary.message
    );
    // a torque non-finite from the start is refused before the run
    let e = scenario(ATWOOD, &["bobbin.torque=\"0/0\""]).unwrap_err();
    assert!(
        e.contains("bobbin.torque") && e.contains("NaN at the start"),
        "{e}"
    );
}

/// `run.energy_account`'s booked jumps and largest drift (relative) of `s`.
fn energy_jumps(s: &Scenario) -> (Real, Real) {
    let report = Run::new(s).execute(&mut [], &AtomicBool::new(false));
    assert_eq!(report.summary.status, Status::Completed);
    let summary = &report.summary;
    (
        summary.energy_event_jumps.unwrap(),
        summary.energy_drift_max.unwrap(),
    )
}

#[test]
fn exact_descents_leave_the_reel_where_the_node_joins_without_a_jump() {
    // At its descent angle the node is at Q with the reel's surface velocity
    // and the boundary link's rest length is l0: the node joins the thread
    // without a change of energy (its kinetic energy moves from the reel's
    // wound inertia to the node; the link becomes an inner one at the same
    // stretch). Located on the step's interpolant and landed by Newton's
    // method on the integrated phi, exact descents book none to round-off
    // (1.1e-14 J measured with RK4, below 1e-16 J with the SDIRKs); a descent
    // at the end of a 5 ms step books the stretch of a node carried past Q.
    let sets = |method: &str, events: &str, step: &str| {
        scenario(
            ATWOOD,
            &[
                &format!("integrator.method=\"{method}\""),
                &format!("integrator.descent_events=\"{events}\""),
                &format!("integrator.step={step}"),
                "run.energy_account=true",
            ],
        )
        .unwrap()
    };
    for (method, step) in [
        ("rk4", "\"auto\""),
        ("sdirk2", "0.005"),
        ("sdirk2", "\"auto\""),
        ("sdirk3", "\"auto\""),
    ] {
        let s = sets(method, "exact", step);
        let (jumps, drift) = energy_jumps(&s);
        eprintln!("{method} at {step}, exact: jumps {jumps:e} J, drift {drift:e}");
        // 0.3 J turn from potential into kinetic energy over the run
        assert!(jumps.abs() < 1e-12, "{method} {step}: {jumps:e} J");
        assert!(drift < 1e-5, "{method} {step}: {drift:e}");
    }
    let late = sets("sdirk2", "end_of_step", "0.005");
    let (jumps, _) = energy_jumps(&late);
    eprintln!("sdirk2 at 0.005, end of step: jumps {jumps:e} J");
    assert!(jumps.abs() > 1e-3, "{jumps:e}");
}

#[test]
fn plan_counts_a_reel_that_deploys_before_its_end_time_by_running_it() {
    // the light reel deploys its metre at 0.45 s of the 2 s asked for: a
    // pilot that ran it whole took exactly its steps (it is not extrapolated
    // to the end time)
    let s = scenario(
        ATWOOD,
        &[
            "integrator.method=\"sdirk2\"",
            "bobbin.inertia=5e-12",
            "run.end_time=2.0",
        ],
    )
    .unwrap();
    let estimate = unspool::batch::plan::estimate(std::slice::from_ref(&s), 1);
    let run = Run::new(&s).execute(&mut [], &AtomicBool::new(false));
    assert_eq!(run.summary.status, Status::Completed);
    assert!(run.outcome.t_end < 0.5, "{}", run.outcome.t_end);
    assert_eq!(estimate.runs[0].piloted, Some(1.0));
    assert_eq!(estimate.runs[0].steps, run.outcome.integrator_steps);
}
