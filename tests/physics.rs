//! Physics checks: exact solutions, invariants, convergence order and the
//! paper's results, each with its tolerance derived (not copied from output).

use std::sync::atomic::AtomicBool;

use unspool::integrate::{BobbinNodes, DescentEvents, MethodKind, Stepping};
use unspool::math::Real;
use unspool::model::cases;
use unspool::model::stability::StabilityBounds;
use unspool::model::state::State;
use unspool::model::{Bobbin, BobbinLaw, Boundary, Model, Thread};
use unspool::run::record::RunRecord;
use unspool::run::{
    Observer, ObserverError, Outcome, RunPlan, Sample, Simulation, StepPlan, Termination,
};

mod common;
use common::{RK4_EXACT, implicit};

const EPS: Real = Real::EPSILON;

/// Runs `model` from t = 0 to full deployment at the RK4 auto step, calling
/// `observe` at every `sample_every`-th step.
fn run_full(model: &Model, sample_every: u64, observer: &mut dyn Observer) -> (Outcome, Real) {
    let h = StabilityBounds::of(model).auto_step(0.01);
    let outcome = run_full_with(model, Stepping::REFERENCE, h, sample_every, observer);
    (outcome, h)
}

/// Runs `model` from t = 0 to full deployment with `stepping` at step `h` [s].
fn run_full_with(
    model: &Model,
    stepping: Stepping,
    h: Real,
    sample_every: u64,
    observer: &mut dyn Observer,
) -> Outcome {
    let plan = RunPlan {
        steps: StepPlan::Fixed {
            step: h,
            sample_every,
            off_grid: None,
        },
        end_time: model.full_deployment_time().unwrap(),
        ends_fully_deployed: true,
    };
    Simulation::new(model, stepping, 0).run(&plan, &mut [observer], &AtomicBool::new(false))
}

struct FnObserver<F: FnMut(&Sample<'_>)>(F);
impl<F: FnMut(&Sample<'_>)> Observer for FnObserver<F> {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        (self.0)(s);
        Ok(())
    }
}

/// Largest deviations (x, y, z) of the descended nodes from the exact free
/// unwinding `x = r·(φ − (i−1)·Δφ), y = 0, z = r` over every step, at the
/// RK4 auto step.
fn free_unwind_deviation(model: &Model) -> (Outcome, Real, [Real; 3]) {
    let h = StabilityBounds::of(model).auto_step(0.01);
    let (outcome, worst) = free_unwind_deviation_with(model, Stepping::REFERENCE, h);
    (outcome, h, worst)
}

fn free_unwind_deviation_with(model: &Model, stepping: Stepping, h: Real) -> (Outcome, [Real; 3]) {
    let r = model.bobbin.radius;
    let mut worst = [0.0 as Real; 3];
    let outcome = run_full_with(
        model,
        stepping,
        h,
        1,
        &mut FnObserver(|s: &Sample<'_>| {
            for i in 0..s.descended {
                let p = s.state.pos.get(i);
                let exact_x = r * (s.phi - model.descent_angle(i));
                worst[0] = worst[0].max((p.x - exact_x).abs());
                worst[1] = worst[1].max(p.y.abs());
                worst[2] = worst[2].max((p.z - r).abs());
            }
        }),
    );
    (outcome, worst)
}

#[test]
fn free_unwinding_with_the_tangent_boundary_is_the_exact_solution() {
    // 30 nodes, Δφ = 0.69 rad: 29 descents, none on a step boundary.
    let model = cases::free_unwind(0.2, 30, Boundary::Tangent);
    let (outcome, h, [dx, dy, dz]) = free_unwind_deviation(&model);
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    assert_eq!(outcome.descents, 28);
    let r = model.bobbin.radius;
    let overshoot = model.bobbin.law.max_rate() * h; // angle a node can pass Q by within one step
    // Groups are frozen during a step, so a node leaves up to `overshoot` past
    // Q on the circle: z is then r·cos δ (off by r(1 − cos δ) ≤ r·δ²/2) and x is
    // r·sin δ instead of r·δ (off by ≤ r·δ³/6). Its velocity is turned to the
    // exact (r·φ̇, 0, 0), its link to Q is at rest to O(δ³), so nothing grows
    // from there. On top: round-off of positions of size L over the run.
    let round_off = 64.0 * EPS * (model.thread.length + r);
    assert!(
        dz <= r * (1.0 - overshoot.cos()) + round_off,
        "z off the line by {dz:e} m"
    );
    assert!(
        dx <= r * overshoot.powi(3) / 6.0 + round_off,
        "x off the exact position by {dx:e} m"
    );
    // no term of this scene has a y component
    assert_eq!(dy, 0.0);
}

#[test]
fn several_nodes_leaving_in_one_step_still_join_the_line() {
    // l0 = 0.1 mm and r·φ̇·h = 0.35 mm: about 3.5 nodes leave each step; each is
    // turned in order to follow the one before, so the free thread is still the
    // exact solution within the frozen-group bound.
    let model = Model::new(
        Thread::new(0.01, 0.000735, 101, 1e-3),
        Bobbin {
            radius: 0.01,
            pitch: 0.0,
            law: BobbinLaw::Constant { rate: 3.5 },
        },
        None,
    );
    let h = 0.01;
    assert!(h < StabilityBounds::of(&model).rk4_step);
    let r = model.bobbin.radius;
    assert!(
        r * 3.5 * h > 3.0 * model.l0,
        "the case must release several nodes per step"
    );
    let plan = RunPlan {
        steps: StepPlan::Fixed {
            step: h,
            sample_every: 1,
            off_grid: None,
        },
        end_time: model.full_deployment_time().unwrap(),
        ends_fully_deployed: true,
    };
    let (mut dz, mut dx, mut max_left) = (0.0 as Real, 0.0 as Real, 0usize);
    let mut last = 1;
    let outcome = Simulation::new(&model, Stepping::REFERENCE, 0).run(
        &plan,
        &mut [&mut FnObserver(|s: &Sample<'_>| {
            max_left = max_left.max(s.descended - last);
            last = s.descended;
            for i in 0..s.descended {
                let p = s.state.pos.get(i);
                dz = dz.max((p.z - r).abs());
                dx = dx.max((p.x - r * (s.phi - model.descent_angle(i))).abs());
            }
        })],
        &AtomicBool::new(false),
    );
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    assert!(max_left >= 3, "at most {max_left} nodes left in one step");
    let overshoot = 3.5 * h;
    let round_off = 64.0 * EPS * (model.thread.length + r);
    let z_bound = r * (1.0 - overshoot.cos());
    assert!(dz <= z_bound + round_off, "z off the line by {dz:e} m");
    // With l0 this short the z offsets matter along x too: two neighbours that
    // joined at different offsets stretch their link by up to z²/(2·l0), and
    // the chain answers with axial motion; at most twice that per link, summed
    // over the links, on top of the r·δ³/6 of a node leaving past Q.
    let stretch = z_bound * z_bound / (2.0 * model.l0);
    let x_bound = r * overshoot.powi(3) / 6.0 + 2.0 * stretch * (model.nodes() - 1) as Real;
    assert!(
        dx <= x_bound + round_off,
        "x off by {dx:e} m (bound {x_bound:e} m)"
    );
}

#[test]
fn free_unwinding_with_the_chord_boundary_leaves_the_line() {
    let model = cases::free_unwind(0.2, 30, Boundary::Chord);
    let (outcome, _, [dx, _, dz]) = free_unwind_deviation(&model);
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    let r = model.bobbin.radius;
    // Fig. III.3: the chord link is compressed (chord < arc) and kicks the
    // nodes along Z by a visible fraction of r.
    assert!(
        dz > 0.5 * r,
        "chord boundary stayed within {dz:e} m of the line"
    );
    assert!(dx > 0.5 * r);
}

#[test]
fn nodes_on_the_bobbin_stay_on_the_circle_at_their_angle() {
    // Δφ = 333 rad: nodes 2 and 3 ride the bobbin for 53 turns, ~4e6 steps.
    let model = Model::new(
        Thread {
            epsilon: 1e-9,
            ..Thread::new(10.0, 0.000735, 3, 1e6)
        },
        Bobbin {
            radius: 0.01,
            pitch: 0.0,
            law: BobbinLaw::Constant { rate: 3.5 },
        },
        None,
    );
    let h = StabilityBounds::of(&model).auto_step(0.01);
    let end = 0.999 * model.full_deployment_time().unwrap();
    let steps = (end / h) as u64;
    let mut sim = Simulation::new(&model, Stepping::REFERENCE, 0);
    let (mut worst_position, mut worst_radius, mut worst_angle) =
        (0.0 as Real, 0.0 as Real, 0.0 as Real);
    for k in 1..=steps {
        sim.step_to(k as Real * h).unwrap();
        if k % 1000 == 0 || k == steps {
            for i in sim.descended()..model.nodes() {
                let (exact, _) = model.on_bobbin(i, sim.time());
                let p = sim.state().pos.get(i);
                worst_position = worst_position.max((p - exact).norm());
                worst_radius = worst_radius.max((p.x.hypot(p.z) - 0.01).abs());
                let angle = p.x.atan2(p.z);
                let exact_angle = exact.x.atan2(exact.z);
                worst_angle = worst_angle.max((angle - exact_angle).abs());
            }
        }
    }
    assert_eq!(sim.descended(), 2, "node 2 must still be on the bobbin");
    // RK4 on ẍ = a(t) (the on-bobbin equations depend on t only) has a local
    // error of O(r·(ωh)⁵); with ωh = 2.4e-4 that is 1e-20 m a step, 1e-14 m
    // over the run. What is left is one rounding of |x| ≈ r per step and
    // component at most: N·ε·r.
    let bound = steps as Real * EPS * 0.01;
    assert!(worst_position <= bound, "{worst_position:e} > {bound:e}");
    assert!(worst_radius <= bound);
    assert!(worst_angle <= bound / 0.01);
}

/// A reduced spinning case with soft links (c = 10 N/m) so that the slow
/// motion, not round-off, sets the error at stable steps; d damps the axial
/// modes excited by the descents.
fn soft_heliogyro() -> Model {
    cases::heliogyro(1.0, 6, 10.0, 1e-3)
}

fn advance(
    model: &Model,
    stepping: Stepping,
    t0: Real,
    state: &State,
    t1: Real,
    steps: u64,
) -> State {
    let mut sim = Simulation::from_state(model, stepping, t0, state.clone(), 0);
    let descended = sim.descended();
    for k in 1..=steps {
        sim.step_to(if k == steps {
            t1
        } else {
            t0 + (t1 - t0) * k as Real / steps as Real
        })
        .unwrap();
    }
    assert_eq!(
        sim.descended(),
        descended,
        "the stretch must hold no descent event"
    );
    sim.state().clone()
}

fn distance(a: &State, b: &State) -> Real {
    let nodes = a
        .pos
        .iter()
        .zip(b.pos.iter())
        .chain(a.vel.iter().zip(b.vel.iter()))
        .map(|(p, q)| (p - q).norm());
    let body = [
        (a.spin_rate - b.spin_rate).abs(),
        (a.spin_angle - b.spin_angle).abs(),
    ];
    // NaN-aware maximum: a NaN anywhere makes the distance NaN
    nodes.chain(body).fold(0.0, |m: Real, e| {
        if m.is_nan() || e.is_nan() {
            Real::NAN
        } else {
            m.max(e)
        }
    })
}

/// The soft heliogyro from 1.3 node spacings (two nodes off, one free), and
/// the end of a 1-s stretch without events (the next descent is at 2 spacings
/// = 11.4 s), with the state there from a fine RK4 run.
fn smooth_stretch() -> (Model, Real, Real, State) {
    let model = soft_heliogyro();
    let t0 = 1.3 * model.delta_phi / 3.5;
    let bound = StabilityBounds::of(&model).rk4_step;
    let warm_steps = (t0 / (0.2 * bound)).ceil() as u64;
    let mut sim = Simulation::new(&model, Stepping::REFERENCE, 0);
    for k in 1..=warm_steps {
        sim.step_to(t0 * k as Real / warm_steps as Real).unwrap();
    }
    let start = sim.state().clone();
    (model, t0, t0 + 1.0, start)
}

/// Observed orders `log2(e(h)/e(h/2))` of `stepping` with `2^k` steps over
/// the smooth stretch, `k` in `ks`, against RK4 with 2^18 steps.
fn observed_orders(
    stepping: Stepping,
    ks: std::ops::RangeInclusive<u32>,
) -> (Vec<Real>, Vec<Real>) {
    let (model, t0, t1, start) = smooth_stretch();
    let reference = advance(&model, Stepping::REFERENCE, t0, &start, t1, 1 << 18);
    let errors: Vec<Real> = ks
        .map(|k| {
            distance(
                &advance(&model, stepping, t0, &start, t1, 1 << k),
                &reference,
            )
        })
        .collect();
    let orders = errors.windows(2).map(|p| (p[0] / p[1]).log2()).collect();
    (orders, errors)
}

#[test]
fn rk4_error_falls_sixteen_fold_per_halving_on_a_smooth_stretch() {
    // h from 0.09 to 0.022 of the stability bound (ω_max·h from 0.25 to 0.06:
    // the asymptotic range for the axial modes too); errors 2e-8 … 7e-11, far
    // above the round-off floor (~1e-13) and the reference's own error.
    let bound = StabilityBounds::of(&soft_heliogyro()).rk4_step;
    assert!(1.0 / (1u64 << 11) as Real <= 0.1 * bound);
    let (orders, errors) = observed_orders(Stepping::REFERENCE, 11..=13);
    for order in orders {
        assert!(
            (order - 4.0).abs() <= 0.15,
            "observed order {order}; errors {errors:?}"
        );
    }
}

#[test]
fn angular_momentum_is_conserved_between_events_and_omega_follows_eq18() {
    // The paper's case with c lowered to 1e5 N/m (Fig. IV.4 legitimises it).
    let model = cases::paper_heliogyro(20, 1e5, 1e-3);
    let (mut drift, mut rel18) = (0.0 as Real, 0.0 as Real);
    let (outcome, _) = run_full(
        &model,
        100,
        &mut FnObserver(|s: &Sample<'_>| {
            let spin = s.diagnostics.spin.unwrap();
            let am = spin.angular_momentum;
            drift = drift.max((am.drift() / am.initial).abs());
            rel18 = rel18.max((spin.spin_rate / spin.spin_rate_eq18 - 1.0).abs());
        }),
    );
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    let steps = outcome.steps as Real;
    // Between events H changes only by RK4's truncation (the step is 0.8 of
    // the bound of the axial modes, which hold almost no energy) and by
    // rounding, which walks like √N·ε. Allow 100× that walk.
    let bound = 100.0 * steps.sqrt() * EPS;
    assert!(drift <= bound, "H drift {drift:e} > {bound:e}");
    // The events themselves add H: a node joins at ρ = (L0, 0, r) with Ω·L0²
    // per unit mass, and the velocity turn adds the rest.
    let am = outcome.angular_momentum.unwrap();
    let jumps = am.event_jumps / am.initial;
    assert!(jumps > 0.0 && jumps < 3e-3, "event jumps {jumps:e}");
    // (18) takes H(0) for a rigid, straight, continuous blade. The run's H
    // grows by the jumps (0.14 %), its lumped masses carry ~0.1 % more inertia
    // than the continuous blade (trapezoidal rule over 19 links), and the
    // blade trails by ~13°: together a few 0.1 %; 0.5 % bounds them.
    assert!(rel18 <= 5e-3, "Omega deviates from (18) by {rel18:e}");
    let final_rel = (am.current - am.initial - am.event_jumps).abs() / am.initial;
    assert!(final_rel <= bound);
}

fn mean_tip_angle(model: &Model) -> (Real, Real) {
    let mut angles = Vec::new();
    let (outcome, _) = run_full(
        model,
        2_000,
        &mut FnObserver(|s: &Sample<'_>| {
            angles.push((s.t, s.diagnostics.delta_upsilon.unwrap().to_degrees()))
        }),
    );
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    let stats = unspool::model::metrics::angle_stats(&angles, 10.0, 10.0);
    (stats.mean.unwrap(), stats.amplitude_rel.unwrap())
}

#[test]
fn tip_angle_barely_depends_on_damping_and_node_count() {
    // Figs. IV.3 / IV.4 on the reduced case (c = 1e5 N/m): the mean Δυ after
    // the transient moves by less than 2 % for d over six decades and for n 20 → 40.
    let base = mean_tip_angle(&cases::paper_heliogyro(20, 1e5, 1e-3));
    let soft = mean_tip_angle(&cases::paper_heliogyro(20, 1e5, 1e-6));
    let hard = mean_tip_angle(&cases::paper_heliogyro(20, 1e5, 1.0));
    let finer = mean_tip_angle(&cases::paper_heliogyro(40, 1e5, 1e-3));
    for (label, (mean, _)) in [("d = 1e-6", soft), ("d = 1", hard), ("n = 40", finer)] {
        let change = (mean / base.0 - 1.0).abs();
        assert!(
            change < 0.02,
            "{label}: mean dv {mean} vs {} ({change:e})",
            base.0
        );
    }
    // a steady angle with small oscillations (under 5 % of the mean), smaller with more nodes
    assert!(base.0 > 1.0, "the blade must trail");
    assert!(
        base.1 < 0.05 && finer.1 < base.1,
        "amplitudes {} (n = 20), {} (n = 40)",
        base.1,
        finer.1
    );
}

#[test]
fn a_step_above_the_bound_diverges_and_is_reported_with_time_and_node() {
    let model = cases::paper_heliogyro(20, 1e5, 1e-3);
    let bound = StabilityBounds::of(&model).rk4_step;
    let plan = RunPlan {
        steps: StepPlan::Fixed {
            step: 1.5 * bound,
            sample_every: 100,
            off_grid: None,
        },
        end_time: 20.0,
        ends_fully_deployed: false,
    };
    let mut finite = true;
    let outcome = Simulation::new(&model, Stepping::REFERENCE, 0).run(
        &plan,
        &mut [&mut FnObserver(|s: &Sample<'_>| {
            finite &= s.state.first_non_finite().is_none();
        })],
        &AtomicBool::new(false),
    );
    match outcome.termination {
        Termination::Diverged {
            t,
            node: Some(node),
        } => {
            assert!(t > 0.0 && t < 20.0);
            assert!((1..=20).contains(&node));
        }
        other => panic!("expected a divergence, got {other:?}"),
    }
    assert!(finite, "a non-finite state reached an observer");
}

#[test]
fn auto_step_runs_stay_finite_at_the_corners() {
    // Stiff, soft, heavily damped, a heavy tip, a light body, many nodes per
    // turn and few: each run for 2 s at the auto step must complete finite.
    let corners: Vec<(&str, Model)> = vec![
        ("stiff c = 1e9", cases::paper_heliogyro(5, 1e9, 0.0)),
        ("soft c = 1e2", cases::paper_heliogyro(20, 1e2, 0.0)),
        ("damped d = 10", cases::paper_heliogyro(20, 1e5, 10.0)),
        ("n = 2", cases::paper_heliogyro(2, 1e6, 1e-3)),
        (
            "many nodes per turn",
            cases::free_unwind(0.05, 400, Boundary::Tangent),
        ),
        ("chord", cases::free_unwind(0.2, 30, Boundary::Chord)),
        ("light body", {
            let mut m = cases::paper_heliogyro(20, 1e5, 1e-3);
            m.spacecraft.as_mut().unwrap().inertia = 1e-7;
            m
        }),
        ("fast spin", {
            let mut m = cases::paper_heliogyro(20, 1e5, 1e-3);
            m.spacecraft.as_mut().unwrap().spin_rate = 600.0;
            m
        }),
    ];
    for (label, model) in corners {
        let h = StabilityBounds::of(&model).auto_step(0.01);
        let end = model.full_deployment_time().unwrap().min(2.0);
        let plan = RunPlan {
            steps: StepPlan::Fixed {
                step: h,
                sample_every: 1000,
                off_grid: None,
            },
            end_time: end,
            ends_fully_deployed: false,
        };
        let mut largest = 0.0 as Real;
        let outcome = Simulation::new(&model, Stepping::REFERENCE, 0).run(
            &plan,
            &mut [&mut FnObserver(|s: &Sample<'_>| {
                largest = largest.max(s.state.vel.iter().map(|v| v.norm()).fold(0.0, Real::max));
            })],
            &AtomicBool::new(false),
        );
        assert!(
            matches!(
                outcome.termination,
                Termination::EndTime | Termination::FullyDeployed
            ),
            "{label}: {:?}",
            outcome.termination
        );
        assert!(largest.is_finite(), "{label}");
    }
}

fn sdirk2(descent_events: DescentEvents) -> Stepping {
    implicit(MethodKind::Sdirk2, descent_events, 50)
}

#[test]
fn exact_descents_leave_each_node_on_the_line() {
    // With the step split at each descent time a node leaves exactly at Q with
    // the velocity (r·φ̇, 0, 0): the frozen-group overshoot r(1 − cos δ) of the
    // reference is gone, whatever the step.
    let model = cases::free_unwind(0.2, 30, Boundary::Tangent);
    let r = model.bobbin.radius;
    let (_, h, [_, _, dz_end]) = free_unwind_deviation(&model);
    let (outcome, [dx, dy, dz]) = free_unwind_deviation_with(&model, RK4_EXACT, h);
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    assert_eq!(outcome.descents, 28);
    assert_eq!(
        outcome.integrator_steps,
        outcome.steps + 28,
        "one split per descent"
    );
    // left: the rounding of the on-bobbin circle (N·ε·r, see the on-bobbin
    // test) and of positions of size L
    let bound = outcome.steps as Real * EPS * r + 64.0 * EPS * (model.thread.length + r);
    assert!(
        dz <= bound && dx <= bound && dy == 0.0,
        "{dx:e} {dz:e} > {bound:e}"
    );
    assert!(dz < 1e-3 * dz_end, "exact {dz:e} vs end of step {dz_end:e}");

    // The same with sdirk2 at 400 times the RK4 step (10 ms, far past RK4's
    // bound): every stage is solved to 1e-14·L, so the line holds to that
    // times the stages.
    let h = 0.01;
    assert!(h > 100.0 * StabilityBounds::of(&model).rk4_step);
    let (outcome, [dx, dy, dz]) =
        free_unwind_deviation_with(&model, sdirk2(DescentEvents::Exact), h);
    assert_eq!(outcome.termination, Termination::FullyDeployed);
    let stages = 2.0 * outcome.integrator_steps as Real;
    let bound = stages * 1e-14 * model.thread.length;
    assert!(
        dz <= bound && dx <= bound && dy == 0.0,
        "{dx:e} {dz:e} > {bound:e}"
    );
}

#[test]
fn sdirk2_on_the_bobbin_law_avoids_the_kick_of_its_phase_lag() {
    // MODEL.md integrates the on-bobbin accelerations (2). A second-order
    // method's phase error on the circle, ~(ωh)³/… per step, adds up until a
    // node leaves; the boundary link then starts off its rest length. With
    // sdirk2 at 10 ms (ω·h = 0.035) that breaks the exact free solution by
    // more than r, while resetting the nodes to the law keeps it to 1e-9 m.
    let model = cases::free_unwind(0.2, 30, Boundary::Tangent);
    let integrated = Stepping {
        bobbin_nodes: BobbinNodes::Integrated,
        ..sdirk2(DescentEvents::Exact)
    };
    let (_, [_, _, dz_integrated]) = free_unwind_deviation_with(&model, integrated, 0.01);
    let (_, [_, _, dz_law]) =
        free_unwind_deviation_with(&model, sdirk2(DescentEvents::Exact), 0.01);
    assert!(
        dz_integrated > 0.1 * model.bobbin.radius,
        "{dz_integrated:e}"
    );
    assert!(dz_law < 1e-9, "{dz_law:e}");
}

#[test]
fn sdirk2_error_falls_fourfold_per_halving_on_a_smooth_stretch() {
    // Second order once the axial modes are resolved too: h = 1/1024 … 1/4096 s
    // (ω_max·h from 0.5 to 0.13; at ω_max·h ≈ 2 the stiff components reduce
    // the observed order to about 1), errors far above the Newton tolerance
    // (1e-14·L per stage).
    let (orders, errors) = observed_orders(sdirk2(DescentEvents::EndOfStep), 10..=12);
    eprintln!("sdirk2 errors {errors:?}, observed orders {orders:?}");
    for order in orders {
        assert!(
            (order - 2.0).abs() <= 0.2,
            "observed order {order}; errors {errors:?}"
        );
    }
}

/// `Δυ(t)` RMS difference [deg] between `stepping` at `h` and the RK4
/// reference on `model`, both with exact descents, and the Newton counts.
fn dv_against_rk4(model: &Model, stepping: Stepping, h: Real) -> (Real, Outcome) {
    let sampled = |stepping: Stepping, h: Real| {
        let mut record = RunRecord::default();
        let every = ((0.01 / h).round() as u64).max(1);
        let outcome = run_full_with(model, stepping, h, every, &mut record);
        assert_eq!(outcome.termination, Termination::FullyDeployed);
        (record.dv_deg, outcome)
    };
    let rk4_h = StabilityBounds::of(model).auto_step(0.01);
    let (reference, _) = sampled(RK4_EXACT, rk4_h);
    let (rows, outcome) = sampled(stepping, h);
    let (rms, _, samples) = unspool::model::metrics::compare_series(&rows, &reference).unwrap();
    assert!(samples as Real > 0.9 * model.full_deployment_time().unwrap() / 0.01);
    (rms, outcome)
}

#[test]
fn sdirk2_agrees_with_rk4_on_a_reduced_heliogyro() {
    // 1 m blade in 6 nodes at c = 1e5 N/m: RK4's stable step is 5.4e-5 s;
    // sdirk2 at about 37 and 18 times that. Both locate the descents exactly, so what
    // is left is sdirk2's O(h²) error: a quarter per halving (asserted: under a
    // third), and at the finer step under 0.01° over the whole deployment.
    let model = cases::heliogyro(1.0, 6, 1e5, 1e-3);
    let rk4_h = StabilityBounds::of(&model).rk4_step;
    let h = 2e-3;
    assert!(h > 30.0 * rk4_h);
    let (coarse, _) = dv_against_rk4(&model, sdirk2(DescentEvents::Exact), h);
    let (fine, outcome) = dv_against_rk4(&model, sdirk2(DescentEvents::Exact), h / 2.0);
    eprintln!(
        "dv RMS against RK4: {coarse:e}° at {h} s, {fine:e}° at {} s; Newton {:?}",
        h / 2.0,
        outcome.newton
    );
    assert!(
        fine < coarse / 3.0,
        "dv RMS {coarse:e}° at h, {fine:e}° at h/2"
    );
    assert!(fine < 0.01, "dv RMS {fine:e}°");
    // the iteration: quadratic convergence gives two or three iterations a stage
    let newton = outcome.newton.unwrap();
    let mean = newton.iterations as Real / newton.stages as Real;
    assert!(mean < 3.0, "{mean} Newton iterations per stage");
    assert_eq!(outcome.halvings, 0);
}

#[test]
fn samples_between_step_times_cut_their_steps_and_keep_rk4s_order() {
    // A fixed step that does not divide the sample interval (0.02 s / 75.5):
    // the samples stay on the interval's multiples and cut the steps they
    // fall in. (They were moved to every 75 steps, 0.01987 s, and a study
    // compared them with the reference interpolated between its own
    // samples: an error of 1e-3 deg that was the interpolation's.) Against a
    // fine reference, the error at that step is RK4's: 2^4 that at half of it.
    let model = cases::heliogyro(0.5, 8, 1e3, 1e-3);
    let interval = 0.02;
    let sampled = |h: Real| {
        let plan = RunPlan {
            steps: StepPlan::fixed(h, interval),
            end_time: model.full_deployment_time().unwrap(),
            ends_fully_deployed: true,
        };
        let mut record = RunRecord::default();
        let outcome = Simulation::new(&model, RK4_EXACT, 0).run(
            &plan,
            &mut [&mut record],
            &AtomicBool::new(false),
        );
        assert_eq!(outcome.termination, Termination::FullyDeployed);
        record.dv_deg
    };
    let coarse_h = interval / 75.5;
    assert!(coarse_h < StabilityBounds::of(&model).rk4_step);
    let coarse = sampled(coarse_h);
    let fine = sampled(coarse_h / 2.0);
    let reference = sampled(interval / 2000.0);
    // every sample on the interval's multiples (the last at the end)
    for (k, &(t, _)) in coarse.iter().enumerate().take(coarse.len() - 1) {
        assert!(
            (t - k as Real * interval).abs() < 1e-12,
            "sample {k} at {t}"
        );
    }
    // the same times as the finer step's, whose samples are step times
    assert_eq!(coarse.len(), fine.len());
    assert!(
        coarse
            .iter()
            .zip(&fine)
            .all(|(a, b)| (a.0 - b.0).abs() < 1e-12)
    );
    let error = |run: &[(Real, Real)]| {
        unspool::model::metrics::compare_series(run, &reference)
            .unwrap()
            .0
    };
    let (e_coarse, e_fine) = (error(&coarse), error(&fine));
    eprintln!("dv RMS error {e_coarse:e} deg at h, {e_fine:e} deg at h/2");
    let ratio = e_coarse / e_fine;
    assert!(
        (8.0..=32.0).contains(&ratio),
        "ratio {ratio}: {e_coarse:e} / {e_fine:e}"
    );
}

#[test]
fn an_expression_laws_rates_are_its_exact_derivatives_however_many_its_factors() {
    // phi = 3.5 t cosh(t)^124, a product of 126 factors (125 operators,
    // within the limit): its rates by the closed form, c = cosh t, s = sinh t,
    // phi' = 3.5 (c^k + k t c^(k-1) s),
    // phi'' = 3.5 (2 k c^(k-1) s + k t ((k-1) c^(k-2) s^2 + c^k)).
    // A symbolic second derivative of this product grows with the cube of
    // its factors (over 5.8 GB; 36 factors took 126 s and 855 MB)
    let k = 124;
    let text = format!("3.5*t*{}", vec!["cosh(t)"; k].join("*"));
    let scenario = common::SMALL.replace(
        "rate = 3.5\n",
        &format!("law = \"expression\"\nphi = \"{text}\"\n"),
    ) + "[run]\nend_time = 0.02\n";
    let scenario = common::scenario(&scenario, &[]);
    let k = k as i32;
    let kf = Real::from(k);
    for t in [0.0, 0.007, 0.02] {
        let (c, s) = (Real::cosh(t), Real::sinh(t));
        let rate = 3.5 * (c.powi(k) + kf * t * c.powi(k - 1) * s);
        let acceleration = 3.5
            * (2.0 * kf * c.powi(k - 1) * s
                + kf * t * ((kf - 1.0) * c.powi(k - 2) * s * s + c.powi(k)));
        let law = scenario.model.bobbin.law.kinematics(t);
        assert!((law.phi - 3.5 * t * c.powi(k)).abs() <= 1e-14 * law.phi.abs().max(1e-3));
        assert!(
            (law.phi_dot - rate).abs() <= 1e-13 * rate,
            "{} against {rate}",
            law.phi_dot
        );
        assert!(
            (law.phi_ddot - acceleration).abs() <= 1e-12 * acceleration.abs().max(1.0),
            "{} against {acceleration}",
            law.phi_ddot
        );
    }
}
