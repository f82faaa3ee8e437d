//! The Archimedean spiral (`bobbin.pitch`) and the pay-out-speed law, with
//! known answers: the paid-out length `s(φ)`, the law's `φ(t)` against its
//! closed form, and free unwinding from a spiral against its exact solution.
//! (At pitch 0 every output is bitwise the paper's model: the golden digests
//! of `tests/outputs.rs` hold through the spiral.)

use std::path::Path;
use std::sync::atomic::AtomicBool;

use unspool::batch::Run;
use unspool::math::{Real, Vec3};
use unspool::model::cases::free_unwind_state;
use unspool::model::{BobbinLaw, Model, RateProfile, Winding};
use unspool::run::{Observer, ObserverError, Sample, Status};
use unspool::scenario::{Scenario, ScenarioFile};

mod common;

/// A blade of 1 m in 11 nodes wound with a 0.1 mm pitch on a 1 cm core
/// (the outer turn at 11.48 mm), paid out at 3.5 cm/s, no forces, no body.
const SPIRAL: &str = r#"
name = "spiral"
[thread]
length = 1.0
linear_density = 0.000735
nodes = 11
stiffness = 1e4
damping = 1e-4
[bobbin]
radius = 0.01
pitch = 1e-4
law = "payout_speed"
speed = 0.035
[output]
sample_interval = 0.05
"#;

fn scenario(text: &str, overrides: &[&str]) -> Result<Scenario, String> {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    ScenarioFile::parse(Path::new("spiral.toml"), text, &overrides)
        .and_then(|f| f.expand())
        .map(|mut s| s.remove(0))
        .map_err(|e| e.to_string())
}

#[test]
fn the_spiral_pays_out_its_arc_length_and_ends_on_the_core() {
    let (core, pitch, length) = (0.01, 1e-4, 1.0);
    let w = Winding::new(core, pitch, length);
    // the outer radius from the area of the wound film, π(R² − r²) = pitch·L
    let area = std::f64::consts::PI * (w.outer_radius.powi(2) - core * core);
    assert!((area - pitch * length).abs() < 1e-15, "{area:e}");
    // s(φ) = ∫ R dφ by Simpson's rule (exact for the linear R(φ), to round-off)
    let end = w.angle_of(length);
    let simpson = |a: Real, b: Real| {
        (b - a) / 6.0 * (w.radius(a) + 4.0 * w.radius(0.5 * (a + b)) + w.radius(b))
    };
    for k in 0..=10 {
        let phi = end * k as Real / 10.0;
        let s = w.paid_out_between(0.0, phi);
        assert!((s - simpson(0.0, phi)).abs() < 1e-14, "s({phi}) = {s}");
        assert!((w.angle_of(s) - phi).abs() < 1e-12 * end.max(1.0));
    }
    // the whole thread is off when the unwinding reaches the core
    assert!((w.radius(end) - core).abs() < 1e-15);
    let s = scenario(SPIRAL, &[]).unwrap();
    let m = &s.model;
    for i in 0..m.nodes() {
        let paid = m.paid_out(m.descent_angle(i));
        assert!((paid - i as Real * m.l0).abs() < 1e-14, "node {i}: {paid}");
        assert!((m.node_radius[i] - w.radius(m.descent_angle(i))).abs() < 1e-16);
    }
    assert!((m.full_deployment_angle() - end).abs() < 1e-12);
}

#[test]
fn the_payout_speed_law_is_its_closed_form() {
    let w = Winding::new(0.01, 1e-4, 1.0);
    let speed = 0.035;
    let law = BobbinLaw::PayoutSpeed {
        speeds: RateProfile::constant(speed),
        winding: w,
    };
    let a = w.growth;
    for k in 0..=20 {
        let t = 28.0 * k as Real / 20.0;
        // the quadratic a·φ² − R·φ + v·t = 0 in its textbook form
        let r = w.outer_radius;
        let phi = (r - (r * r - 4.0 * a * speed * t).sqrt()) / (2.0 * a);
        let kin = law.kinematics(t);
        assert!(
            (kin.phi - phi).abs() <= 1e-10 * phi.max(1.0),
            "t = {t}: {} vs {phi}",
            kin.phi
        );
        // the surface speed at Q is the pay-out speed
        assert!((w.radius(kin.phi) * kin.phi_dot - speed).abs() < 1e-15);
        // φ̈ by a central difference of φ̇
        let dt = 1e-4;
        let fd = (law.kinematics(t + dt).phi_dot - law.kinematics((t - dt).max(0.0)).phi_dot)
            / (t + dt - (t - dt).max(0.0));
        assert!((kin.phi_ddot - fd).abs() < 1e-6 * kin.phi_ddot.abs().max(1e-9));
        // the inverse
        let back = law.time_of_angle(kin.phi).unwrap();
        assert!((back - t).abs() < 1e-12 * t.max(1.0), "{back} vs {t}");
    }
}

#[test]
fn a_profile_of_payout_speeds_pays_out_its_integral() {
    // the speed ramps from 0 to 5 cm/s over 10 s, then holds: s(t) = v·t²/(2·T)
    // on the ramp, then v·(t − T/2)
    let both = scenario(SPIRAL, &["bobbin.speed_profile=[[0.0, 0.0], [10.0, 0.05]]"]);
    assert!(both.unwrap_err().contains("one or the other"));
    let text = SPIRAL.replace(
        "speed = 0.035",
        "speed_profile = [[0.0, 0.0], [10.0, 0.05]]",
    );
    let s = scenario(&text, &[]).unwrap();
    let m = &s.model;
    let w = m.winding;
    let paid = |t: Real| {
        if t < 10.0 {
            0.05 * t * t / 20.0
        } else {
            0.05 * (t - 5.0)
        }
    };
    for k in 1..=40 {
        let t = 0.5 * k as Real;
        let kin = m.bobbin.law.kinematics(t);
        assert!((m.paid_out(kin.phi) - paid(t)).abs() < 1e-14, "t = {t}");
        let speed = if t < 10.0 { 0.005 * t } else { 0.05 };
        assert!(
            (w.radius(kin.phi) * kin.phi_dot - speed).abs() < 1e-15,
            "t = {t}"
        );
        let back = m.bobbin.law.time_of_angle(kin.phi).unwrap();
        assert!((back - t).abs() < 1e-9 * t, "t = {t}: {back}");
    }
    // the ramp's end is a breakpoint where adaptive steps end
    assert_eq!(m.bobbin.law.next_breakpoint(3.0), Some(10.0));
    // a negative speed would turn the reel backwards
    let backwards = SPIRAL.replace(
        "speed = 0.035",
        "speed_profile = [[0.0, 0.01], [1.0, -0.01]]",
    );
    let e = scenario(&backwards, &[]).unwrap_err();
    assert!(
        e.contains("bobbin.speed_profile[1]") && e.contains("backwards"),
        "{e}"
    );
}

#[test]
fn past_the_core_the_payout_speed_law_holds_the_cores_rate() {
    // a released thread flies on after the reel is empty: φ goes on at the
    // core's rate instead of running into R = 0
    let w = Winding::new(0.01, 1e-4, 1.0);
    let speed = 0.035;
    let law = BobbinLaw::PayoutSpeed {
        speeds: RateProfile::constant(speed),
        winding: w,
    };
    let emptied = 1.0 / speed;
    assert!((law.next_breakpoint(0.0).unwrap() - emptied).abs() < 1e-12);
    let (before, after) = (
        law.kinematics(emptied * (1.0 - 1e-12)),
        law.kinematics(emptied),
    );
    assert!((before.phi - after.phi).abs() < 1e-9 && (before.phi_dot - after.phi_dot).abs() < 1e-9);
    for k in 1..=5 {
        let t = emptied * (1.0 + k as Real);
        let kin = law.kinematics(t);
        assert_eq!(kin.phi_dot, speed / 0.01);
        assert_eq!(kin.phi_ddot, 0.0);
        assert!((law.time_of_angle(kin.phi).unwrap() - t).abs() < 1e-12 * t);
    }
}

/// The worst departures of a run of `model` from the spiral's
/// free-unwinding solution.
struct Departures<'m> {
    model: &'m Model,
    /// Largest `|x − x_exact|` of a descended node [m].
    along: Real,
    /// Largest distance of a descended node from its line `y = 0, z = R_i` [m].
    off_line: Real,
    /// Largest `|length − l0|` of a link between descended nodes [m].
    stretch: Real,
    /// Largest `|s(φ) − v·t|` of the reported deployed length [m].
    paid_out: Real,
    /// The pay-out speed [m/s].
    speed: Real,
}

impl Observer for Departures<'_> {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        let m = self.model;
        let exact = free_unwind_state(m, s.t);
        for i in 0..s.descended {
            let p = s.state.pos.get(i);
            self.along = self.along.max((p.x - exact.pos.get(i).x).abs());
            self.off_line = self.off_line.max(p.y.hypot(p.z - m.node_radius[i]));
            if i + 1 < s.descended {
                let link: Vec3 = s.state.pos.get(i + 1) - p;
                self.stretch = self.stretch.max((link.norm() - m.l0).abs());
            }
        }
        let paid = s.diagnostics.deployed_length - self.speed * s.t;
        self.paid_out = self.paid_out.max(paid.abs());
        Ok(())
    }
}

#[test]
fn free_unwinding_from_a_spiral_keeps_each_node_on_its_line() {
    // Paid out at a constant speed, every node leaves at that speed from its
    // own turn's height R_i and, with no forces, flies on along z = R_i: two
    // neighbours are then a chord of height ΔR = R_i − R_{i+1} over a
    // horizontal l0, stretched by δ = ΔR²/(2·l0) (1e-7 m here). The links
    // take that up by drawing the nodes together: each node stays on its
    // line to well under δ, within (n − 1)·δ of its exact place along it,
    // and no link is stretched by more than δ.
    for method in ["rk4", "sdirk2", "sdirk3"] {
        let s = scenario(SPIRAL, &[&format!("integrator.method=\"{method}\"")]).unwrap();
        let m = &s.model;
        let delta_r = (0..m.nodes() - 1)
            .map(|i| m.node_radius[i] - m.node_radius[i + 1])
            .fold(0.0, Real::max);
        let stretch_bound = delta_r * delta_r / (2.0 * m.l0);
        let mut d = Departures {
            model: m,
            along: 0.0,
            off_line: 0.0,
            stretch: 0.0,
            paid_out: 0.0,
            speed: 0.035,
        };
        let report = Run::new(&s).execute(&mut [&mut d], &AtomicBool::new(false));
        assert_eq!(report.summary.status, Status::Completed, "{method}");
        eprintln!(
            "{method}: delta {stretch_bound:.2e} m; off the line {:.2e}, along {:.2e}, \
             stretch {:.2e}, s - v t {:.2e}",
            d.off_line, d.along, d.stretch, d.paid_out
        );
        assert!(
            d.paid_out < 1e-14,
            "{method}: s(phi(t)) - v t = {:e}",
            d.paid_out
        );
        assert!(
            d.off_line < 0.1 * stretch_bound,
            "{method}: {:e}",
            d.off_line
        );
        assert!(
            d.along < 2.0 * (m.nodes() - 1) as Real * stretch_bound,
            "{method}: {:e}",
            d.along
        );
        assert!(d.stretch < stretch_bound, "{method}: {:e}", d.stretch);
    }
}

#[test]
fn a_spiral_too_coarse_for_circular_turns_is_refused() {
    // 1 mm a turn on a 1 cm core leaves the circle by 0.016 rad
    let e = scenario(SPIRAL, &["bobbin.pitch=1e-3"]).unwrap_err();
    assert!(e.contains("bobbin.pitch") && e.contains("rad"), "{e}");
    let e = scenario(SPIRAL, &["bobbin.pitch=-1e-5"]).unwrap_err();
    assert!(e.contains("bobbin.pitch"), "{e}");
    // a speed only with its law, a law with its speed
    let e = scenario(common::SMALL, &["bobbin.speed=0.1"]).unwrap_err();
    assert!(e.contains("bobbin.speed"), "{e}");
    let e = scenario(SPIRAL, &["bobbin.law=\"constant\"", "bobbin.rate=3.5"]).unwrap_err();
    assert!(e.contains("bobbin.speed"), "{e}");
    let e = scenario(SPIRAL, &["bobbin.speed=0"]).unwrap_err();
    assert!(e.contains("bobbin.speed"), "{e}");
}
