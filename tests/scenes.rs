//! Scenes: external forces, bobbin laws, slack links and release,
//! each against a known answer. The scenes are scenario text, parsed and
//! validated as a user's file would be.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use unspool::batch::Run;
use unspool::math::{Isa, Real, Vec3};
use unspool::model::dynamics::{Accelerations, BobbinPhase, accelerations};
use unspool::model::links::link_tension;
use unspool::model::state::State;
use unspool::run::record::Row;
use unspool::run::{Observer, ObserverError, Outcome, Sample, Status};
use unspool::scenario::{Scenario, ScenarioFile};

mod common;
use common::SMALL;

const EPS: Real = Real::EPSILON;

fn scenario(text: &str) -> Scenario {
    ScenarioFile::parse(Path::new("scene.toml"), text, &[])
        .and_then(|f| f.expand())
        .unwrap_or_else(|e| panic!("{e}"))
        .remove(0)
}

/// Runs `s` with `observer`, the plan as validated.
fn run(s: &Scenario, observer: &mut dyn Observer) -> Outcome {
    let report = Run::new(s).execute(&mut [observer], &AtomicBool::new(false));
    assert_eq!(
        report.summary.status,
        Status::Completed,
        "{:?}",
        report.outcome
    );
    report.outcome
}

struct FnObserver<F: FnMut(&Sample<'_>)>(F);
impl<F: FnMut(&Sample<'_>)> Observer for FnObserver<F> {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        (self.0)(s);
        Ok(())
    }
}

fn rows(s: &Scenario) -> Vec<Row> {
    let mut rows = Vec::new();
    run(
        s,
        &mut FnObserver(|sample: &Sample<'_>| rows.push(Row::of(sample))),
    );
    rows
}

/// A 2 m thread of 11 nodes paid out at 1 cm/s, hanging along +X under gravity.
const GROUND_TEST: &str = r#"
[thread]
length = 2.0
linear_density = 0.000735
tip_mass = 0.0005
nodes = 11
stiffness = 1e3
damping = 0.1
[bobbin]
radius = 0.01
rate = 1.0
[[forces]]
kind = "gravity"
acceleration = [9.81, 0.0, 0.0]
[output]
sample_interval = 0.1
"#;

#[test]
fn a_thread_paid_out_along_gravity_carries_its_weight_at_the_boundary() {
    let s = scenario(GROUND_TEST);
    let m = &s.model;
    let g = 9.81;
    let (r, rho, l0) = (m.bobbin.radius, m.thread.linear_density, m.l0);
    let event_spacing = m.delta_phi / 1.0; // s between descents
    let mut checked = 0;
    for row in rows(&s) {
        // away from the start and the descents: each starts an axial
        // transient, damped by d along the links; the chain's lowest axial
        // mode is the slowest (seen here to fall e-fold in about 0.3 s: 1e-2 of the weight 0.5 s
        // after the event, 4e-8 after 3 s); 1e-9 of it bounds what is left after 5 s
        let since_event = row.t % event_spacing;
        if since_event < 5.0 {
            continue;
        }
        checked += 1;
        // Paid out at constant speed, no node accelerates: the boundary link
        // holds exactly the weight of the descended (lumped) masses.
        let lumped: Real = m.mass[..row.descended].iter().sum::<Real>() * g;
        let tension = row.boundary_tension;
        assert!(
            (tension - lumped).abs() <= 1e-9 * lumped,
            "t = {}: tension {tension} N vs lumped weight {lumped} N",
            row.t
        );
        // ... which is the weight of the paid-out thread and tip, r·φ·ρ_L·g +
        // m_k·g, to within half a node (the boundary node stands for the
        // thread on both sides of it).
        let continuous = (m.thread.tip_mass + rho * r * row.phi) * g;
        assert!(
            (tension - continuous).abs() <= 0.5 * rho * l0 * g + 1e-9 * continuous,
            "t = {}: tension {tension} N vs paid-out weight {continuous} N",
            row.t
        );
    }
    assert!(checked > 1000, "{checked} samples checked");
}

/// A 1 m thread of 21 nodes paid out (to 95.5 of its 100 rad) and held,
/// pulled taut along +X by gravity on a heavy 0.1 kg tip, with a uniform
/// sideways load q along +Y and a drag medium to settle it.
const TAUT_STRING: &str = r#"
[thread]
length = 1.0
linear_density = 0.000735
tip_mass = 0.1
nodes = 21
stiffness = 1e5
damping = 1e-2
[bobbin]
radius = 0.01
law = "profile"
profile = [[0.0, 1.0], [95.0, 1.0], [96.0, 0.0]]
[integrator]
method = "sdirk2"
step = 0.01
[run]
end_time = 200.0
[[forces]]
kind = "gravity"
acceleration = [9.81, 0.0, 0.0]
[[forces]]
kind = "uniform"
force = [0.0, 0.01, 0.0]
[[forces]]
kind = "linear_drag"
coefficient = 20.0
[output]
sample_interval = 1.0
mcap = false
"#;

#[test]
fn a_taut_thread_under_a_sideways_load_settles_on_the_string_solution() {
    let s = scenario(TAUT_STRING);
    let m = &s.model;
    let (g, q) = (9.81, 0.01);
    let mut last: Option<State> = None;
    let mut descended = 0;
    run(
        &s,
        &mut FnObserver(|sample: &Sample<'_>| {
            last = Some(sample.state.clone());
            descended = sample.descended;
        }),
    );
    let state = last.unwrap();
    assert_eq!(descended, 20, "the root and node 20 stay");
    let speed = state
        .vel
        .iter()
        .take(descended)
        .map(|v| v.norm())
        .fold(0.0, Real::max);
    assert!(speed < 1e-9, "not settled: {speed} m/s");

    // The lumped chain's equilibrium in closed form: the link beyond node k
    // (from the tip) carries the sum F_k of the loads on nodes 1..k, so it
    // lies along F_k with length rest + |F_k|/c. From Q back to the tip:
    let load = |i: usize| Vec3::new(m.mass[i] * g, q * m.share[i], 0.0);
    let r = m.bobbin.radius;
    // φ(96 s) of the profile: 95 rad, then half a radian while the rate falls to 0
    let phi_end = m.bobbin.law.kinematics(200.0).phi;
    assert!((phi_end - 95.5_f64).abs() < 1e-12);
    let mut position = Vec3::new(0.0, 0.0, r); // Q
    let mut total: Vec3 = (0..descended).map(load).sum();
    let mut exact = vec![Vec3::zeros(); descended];
    for k in (0..descended).rev() {
        let rest = if k + 1 == descended {
            r * (phi_end - m.descent_angle(k))
        } else {
            m.l0
        };
        let length = rest + total.norm() / m.thread.stiffness;
        position += total.normalize() * length;
        exact[k] = position;
        total -= load(k);
    }
    for (k, (p, e)) in state.pos.iter().zip(&exact).enumerate() {
        let off = (p - *e).norm();
        assert!(
            off < 1e-9,
            "node {}: {off:e} m from the chain's equilibrium",
            k + 1
        );
    }

    // The string: with T(x) = g·(m_k + ρ_L·(ℓ − x)) the tension (the weight
    // below x; the sideways load adds only O(slope²)), (T·y')' = −q and
    // T·y' = 0 at the free end give T(x)·y'(x) = q·(ℓ − x), so
    // y(x) = (q/(g·ρ_L))·[u − (m_k/ρ_L)·ln(m_k + ρ_L·u)] from u = ℓ − x to ℓ.
    let (rho, mk) = (m.thread.linear_density, m.thread.tip_mass);
    let tip = state.pos.get(0);
    let ell = tip.x;
    let primitive = |u: Real| u - (mk / rho) * (mk + rho * u).ln();
    let string_y = |x: Real| q / (g * rho) * (primitive(ell) - primitive(ell - x));
    // Tolerance: the small-slope string neglects the load's share of the
    // tension, O(slope²) = (q·ℓ/(m_k·g))² ≈ 1e-4, and the chain differs from
    // the continuum by O((l0/ℓ)²) = 2.5e-3 in the deflection; 1 % bounds both.
    for k in 0..descended {
        let p = state.pos.get(k);
        let y = string_y(p.x);
        assert!(
            (p.y - y).abs() <= 0.01 * string_y(ell),
            "node {}: y = {:e} m, string {y:e} m",
            k + 1,
            p.y
        );
    }
    assert!(tip.y > 0.004, "the load must deflect the tip: {}", tip.y);
}

#[test]
fn sunlight_on_a_straight_blade_facing_the_sun_is_the_flat_plate_value() {
    // The blade on its free-unwinding line along X, the sun along +Z: each node
    // feels p·(1 + ρ)·w·(its length) along −Z (the tip half of it).
    let text = r#"
[thread]
length = 5.0
linear_density = 0.000735
nodes = 20
stiffness = 1e7
[bobbin]
radius = 0.01
rate = 3.5
[[forces]]
kind = "solar_pressure"
width = 0.3
reflectivity = 0.9
sun = [0.0, 0.0, 2.0]
"#;
    let with = scenario(text);
    let m = &with.model;
    let mut bare = m.clone();
    bare.forces.clear();
    let t = 70.0;
    let state = unspool::model::cases::free_unwind_state(m, t);
    let descended = m.descended_at(m.bobbin.law.kinematics(t).phi);
    assert!(descended > 5);
    let (mut a, mut b) = (Accelerations::new(m.nodes()), Accelerations::new(m.nodes()));
    let phase = BobbinPhase::at(m, t);
    let isa = Isa::best();
    accelerations::<false>(
        isa,
        m,
        t,
        &phase,
        descended,
        &state.pos,
        &state.vel,
        &state.scalars(),
        &mut a,
    );
    accelerations::<false>(
        isa,
        &bare,
        t,
        &phase,
        descended,
        &state.pos,
        &state.vel,
        &state.scalars(),
        &mut b,
    );
    let p = unspool::model::forces::SOLAR_PRESSURE_1AU;
    for i in 0..descended {
        let force = (a.acc.get(i) - b.acc.get(i)) * m.mass[i];
        let expected = Vec3::new(0.0, 0.0, -p * (1.0 + 0.9) * 0.3 * m.share[i]);
        assert!(
            (force - expected).norm() <= 1e-9 * expected.norm(),
            "node {}: {force:?} vs {expected:?}",
            i + 1
        );
    }
    for i in descended..m.nodes() {
        assert_eq!(
            a.acc.get(i),
            b.acc.get(i),
            "nodes on the bobbin feel nothing"
        );
    }
}

#[test]
fn an_expression_equal_to_a_built_in_force_gives_the_same_run() {
    // the small spinning case of the CLI tests, with a named constant
    let base = format!("{SMALL}\n[constants]\na = 0.001\n");
    let uniform = scenario(&format!(
        "{base}[[forces]]\nkind = \"uniform\"\nforce = [0.001, 0.0, 0.002]\n"
    ));
    let expression = scenario(&format!(
        "{base}[[forces]]\nkind = \"expression\"\nfx = \"a\"\nfz = \"2*a\"\n"
    ));
    let (u, e) = (rows(&uniform), rows(&expression));
    assert_eq!(u.len(), e.len());
    for (ru, re) in u.iter().zip(&e) {
        assert_eq!(ru.tip, re.tip, "t = {}", ru.t);
        assert_eq!(ru.spin_rate, re.spin_rate);
    }
    // and the force did something
    let bare = rows(&scenario(&base));
    assert_ne!(bare.last().unwrap().tip, u.last().unwrap().tip);
}

#[test]
fn a_ramp_law_pays_out_r_phi_and_releases_each_node_on_time() {
    let text = r#"
[thread]
length = 1.0
linear_density = 0.000735
nodes = 11
stiffness = 1e3
damping = 1e-3
[bobbin]
radius = 0.01
law = "ramp"
rate = 3.5
ramp_time = 20.0
[output]
sample_interval = 0.05
"#;
    let s = scenario(text);
    let m = &s.model;
    let (rate, ramp) = (3.5, 20.0);
    let phi = |t: Real| {
        if t < ramp {
            0.5 * rate / ramp * t * t
        } else {
            rate * (t - 0.5 * ramp)
        }
    };
    // full deployment at φ = 100 rad: past the ramp (35 rad) at 20 + 65/3.5 s
    let full = ramp + (100.0 - 0.5 * rate * ramp) / rate;
    assert!((s.plan.end_time - full).abs() <= 4.0 * EPS * full);
    let rows = rows(&s);
    for row in &rows {
        let exact = m.bobbin.radius * phi(row.t);
        assert!(
            (row.deployed_length - exact).abs() <= 4.0 * EPS * exact.max(1e-300),
            "t = {}: {} vs {exact}",
            row.t,
            row.deployed_length
        );
        // node i has left once φ ≥ (i − 1)·Δφ
        let expected = ((phi(row.t) / m.delta_phi).floor() as usize + 1).min(m.nodes() - 1);
        assert_eq!(row.descended, expected, "t = {}", row.t);
    }
    assert_eq!(rows.last().unwrap().descended, m.nodes() - 1);
}

/// A bobbin that stops dead: the paid-out thread overruns it.
const OVERRUN: &str = r#"
[thread]
length = 1.0
linear_density = 0.000735
tip_mass = 0.0005
nodes = 11
stiffness = 1e3
damping = 1e-3
[bobbin]
radius = 0.01
law = "profile"
profile = [[0.0, 3.5], [10.0, 3.5], [10.01, 0.0]]
[run]
end_time = 12.0
[output]
sample_interval = 0.001
"#;

fn most_compressive_tension(text: &str) -> Real {
    let s = scenario(text);
    let m = s.model.clone();
    let mut least = Real::INFINITY;
    run(
        &s,
        &mut FnObserver(|sample: &Sample<'_>| {
            let d = sample.descended;
            for i in 0..d - 1 {
                least = least.min(link_tension(&m, i, &sample.state.pos, &sample.state.vel));
            }
            least = least.min(sample.diagnostics.boundary_tension);
        }),
    );
    least
}

#[test]
fn tension_only_links_never_push() {
    // the linear links do push when the bobbin stops and the thread overruns it
    let linear = most_compressive_tension(OVERRUN);
    assert!(
        linear < -1e-4,
        "the scene must compress linear links: {linear}"
    );
    let slack = most_compressive_tension(&OVERRUN.replace(
        "damping = 1e-3\n",
        "damping = 1e-3\nlinks = \"tension_only\"\n",
    ));
    assert!(slack >= 0.0, "a tension-only link pushed: {slack} N");
}

#[test]
fn a_released_thread_keeps_its_linear_momentum() {
    let text = format!(
        "{}\n[run]\nrelease = true\nend_time = 17.0\n[output]\nsample_interval = 0.01\n",
        common::small_fixed()
    );
    let s = scenario(&text);
    let m = s.model.clone();
    let full = m.full_deployment_time().unwrap();
    let mut momenta: Vec<(Real, Vec3)> = Vec::new();
    let outcome = run(
        &s,
        &mut FnObserver(|sample: &Sample<'_>| {
            if sample.descended == m.nodes() {
                let p: Vec3 = (0..m.nodes())
                    .map(|i| sample.state.vel.get(i) * m.mass[i])
                    .sum();
                momenta.push((sample.t, p));
            }
        }),
    );
    assert_eq!(
        outcome.descents,
        m.nodes() - 1,
        "every node, the root too, left"
    );
    let (t0, p0) = momenta[0];
    assert!(
        t0 >= full && t0 < full + 0.02,
        "released at {t0} s, full at {full} s"
    );
    assert!(momenta.len() > 200);
    // only the links act once released: internal forces, in pairs. RK4 keeps
    // the sum to rounding: a few ε of the momenta moved per step.
    let scale = m.total_mass() * 3.5 * m.bobbin.radius;
    for (t, p) in &momenta {
        assert!(
            (p - p0).norm() <= 1e-10 * scale,
            "t = {t}: momentum moved by {:e}",
            (p - p0).norm()
        );
    }
}

#[test]
fn with_every_rotating_frame_term_off_the_thread_moves_as_in_a_fixed_frame() {
    let fixed = format!(
        "{}\n[[forces]]\nkind = \"uniform\"\nforce = [0.0, 1e-4, 0.0]\n",
        common::small_fixed()
    );
    let spinning = format!(
        "{fixed}[spacecraft]\ninertia = 0.004\nspin_rate = 6.0\nhub_offset = 0.05\n\
         centrifugal = false\ncoriolis = false\neuler = false\n"
    );
    let (a, b) = (rows(&scenario(&fixed)), rows(&scenario(&spinning)));
    assert_eq!(a.len(), b.len());
    for (ra, rb) in a.iter().zip(&b) {
        assert_eq!(ra.tip, rb.tip, "t = {}", ra.t);
    }
    // each term on its own changes the motion
    for term in ["centrifugal", "coriolis", "euler"] {
        let on = rows(&scenario(&spinning.replace(&format!("{term} = false"), "")));
        assert_ne!(on.last().unwrap().tip, a.last().unwrap().tip, "{term}");
    }
}
