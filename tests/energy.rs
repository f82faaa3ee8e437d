//! The energy account (`run.energy_account`): `E − E(0) − W − Σ jumps`
//! closes to the method's own error — RK4's, which falls as `h⁵` per unit
//! time on the stiff links' vibration; an L-stable method's, which removes
//! that vibration at once — with prescribed laws and a dynamic reel, in a
//! fixed frame and on a spinning body.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use unspool::batch::Run;
use unspool::math::Real;
use unspool::run::{Observer, ObserverError, Sample, Status};
use unspool::scenario::{Scenario, ScenarioFile};

/// A 2 m blade (0.1 m segments, a 0.5 g tip) paid out at 1 cm/s under 1 g
/// along `+X`, undamped, up to 9.5 s: before the first descent (at 10 s).
const HANGING: &str = r#"
name = "hanging"
[thread]
length = 2.0
linear_density = 0.000735
tip_mass = 0.0005
nodes = 21
stiffness = 1e4
damping = 0.0
[bobbin]
radius = 0.01
rate = 1.0
[integrator]
method = "rk4"
[[forces]]
kind = "gravity"
acceleration = [9.81, 0.0, 0.0]
[run]
end_time = 9.5
[output]
sample_interval = 0.05
"#;

fn scenario(file: &str, text: Option<&str>, overrides: &[&str]) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    let text = text.map_or_else(|| std::fs::read_to_string(&path).unwrap(), str::to_string);
    let mut overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    overrides.push("run.energy_account=true".into());
    ScenarioFile::parse(&path, &text, &overrides)
        .and_then(|f| f.expand())
        .map(|mut s| s.remove(0))
        .unwrap()
}

/// Largest `|E − E(0) − W − Σ jumps|` [J] and largest size of the account
/// [J] over the samples.
#[derive(Default)]
struct Drift {
    drift: Real,
    size: Real,
}

impl Observer for Drift {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        let e = s.diagnostics.energy.expect("the account is on");
        self.drift = self.drift.max(e.drift().abs());
        self.size = self.size.max(e.size());
        Ok(())
    }
}

fn drift(s: &Scenario) -> Drift {
    let mut d = Drift::default();
    let report = Run::new(s).execute(&mut [&mut d], &AtomicBool::new(false));
    assert_eq!(report.summary.status, Status::Completed);
    let relative = report.summary.energy_drift_max.unwrap();
    assert!((relative - d.drift / d.size).abs() <= 1e-12 * relative.max(1e-300));
    d
}

#[test]
fn rk4_closes_the_account_to_its_own_error_falling_as_h5() {
    // The tip starts at Q with its link unstretched: gravity then sets it
    // vibrating about its static stretch, and RK4 damps that vibration by
    // |R(iωh)|² = 1 − (ωh)⁶/72 + … a step: the account's drift per unit
    // time falls as h⁵, to round-off.
    let mut last: Option<(Real, Real)> = None;
    for step in ["2.5e-5", "1.25e-5", "6.25e-6"] {
        let d = drift(&scenario(
            "hanging.toml",
            Some(HANGING),
            &[&format!("integrator.step={step}")],
        ));
        eprintln!("h = {step} s: drift {:.3e} J of {:.3e} J", d.drift, d.size);
        if let Some((before, _)) = last {
            assert!(d.drift < before / 16.0, "{:e} after {before:e}", d.drift);
        }
        last = Some((d.drift, d.size));
    }
    // to round-off at the finest step: 1e-10 of the account
    let (drift, size) = last.unwrap();
    assert!(drift < 1e-10 * size, "{drift:e} of {size:e}");
}

#[test]
fn an_l_stable_method_takes_out_the_vibration_the_start_sets_off() {
    // sdirk2 removes the tip's vibration about its static stretch at once:
    // the drift is that vibration's energy, (m_1·g)²/(2c), whatever the step.
    let s = scenario(
        "hanging.toml",
        Some(HANGING),
        &["integrator.method=\"sdirk2\""],
    );
    let m1 = s.model.mass[0];
    let vibration = (m1 * 9.81).powi(2) / (2.0 * s.model.thread.stiffness);
    for step in ["0.01", "0.005"] {
        let d = drift(&scenario(
            "hanging.toml",
            Some(HANGING),
            &[
                "integrator.method=\"sdirk2\"",
                &format!("integrator.step={step}"),
            ],
        ));
        eprintln!(
            "sdirk2, h = {step} s: drift {:.4e} J, (m1 g)^2/2c = {vibration:.4e} J",
            d.drift
        );
        assert!(
            (d.drift - vibration).abs() < 0.01 * vibration,
            "{:e}",
            d.drift
        );
    }
}

#[test]
fn the_account_closes_with_descents_damping_drag_a_spinning_body_and_a_reel() {
    for (file, sets, bound) in [
        // the paper's heliogyro, undamped, softer (c = 1e5), with descents
        (
            "scenarios/paper-heliogyro.toml",
            &[
                "thread.damping=0.0",
                "thread.stiffness=1e5",
                "run.end_time=10.0",
            ][..],
            1e-7,
        ),
        // the same with sdirk2 at a fixed step: its drift is the vibration
        // it removes (1.3e-8 at 0.01 s, 6.2e-9 at 2.5 ms)
        (
            "scenarios/paper-heliogyro.toml",
            &[
                "thread.damping=0.0",
                "thread.stiffness=1e5",
                "run.end_time=10.0",
                "integrator.method=\"sdirk2\"",
                "integrator.step=0.01",
            ][..],
            1e-7,
        ),
        // damped, with drag and a ramp, RK4
        (
            "scenarios/ground-test-gravity.toml",
            &["integrator.method=\"rk4\"", "run.end_time=20.0"][..],
            1e-6,
        ),
        // a self-deploying heliogyro: the reel's energy and the brake's work
        (
            "scenarios/spin-deploy-brake.toml",
            &[
                "integrator.method=\"rk4\"",
                "constants.b=1.5e-5",
                "thread.damping=0.0",
                "thread.stiffness=1e5",
                "run.end_time=30.0",
            ][..],
            1e-5,
        ),
        // the same with sdirk2 at its default tolerance (the reel's φ̈ a
        // bordered unknown; 3.1e-7 measured)
        (
            "scenarios/spin-deploy-brake.toml",
            &[
                "constants.b=1.5e-5",
                "thread.damping=0.0",
                "thread.stiffness=1e5",
                "run.end_time=30.0",
                "integrator.method=\"sdirk2\"",
            ][..],
            1e-6,
        ),
    ] {
        let s = scenario(file, None, sets);
        let d = drift(&s);
        eprintln!(
            "{file}: drift {:.3e} J of {:.3e} J = {:.3e}",
            d.drift,
            d.size,
            d.drift / d.size
        );
        assert!(d.drift < bound * d.size, "{file}: {:e}", d.drift / d.size);
    }
}
