//! `[run]`: when a run ends and what it may cost.

use super::keys::{Default, Key, POSITIVE, ValueKind, scenario_table};
use super::{Checker, ScenarioError};
use crate::integrate::Stepping;
use crate::math::Real;
use crate::model::{Boundary, FrameTerms, Model};
use crate::names::Named;
use crate::run::RunPlan;
use crate::run::estimate::{EstimateMethod, EstimateSetting};
use crate::run::plan::StepPlan;

/// `run.max_node_steps` by default: about 6 CPU-days at 50 ns per node-step.
pub const DEFAULT_MAX_NODE_STEPS: Real = 1e13;

scenario_table! {
    /// `[run]`.
    RawRun = "run" {
        end_time: f64 => Key::new(
            POSITIVE,
            "s",
            Default::Derived("full deployment"),
            "end time; the run also ends at full deployment",
        );
        max_node_steps: f64 => Key::new(
            POSITIVE,
            "-",
            Default::Number(DEFAULT_MAX_NODE_STEPS),
            "a run planned for more steps x nodes is refused (1e13 is about 6 CPU-days at 50 ns per node-step)",
        );
        release: bool => Key::new(
            ValueKind::Boolean,
            "-",
            Default::Bool(false),
            "the root node leaves at full deployment and the thread flies free (needs run.end_time)",
        );
        error_estimate: EstimateSetting => Key::new(
            ValueKind::ChoiceOrBoolean(EstimateSetting::NAMES),
            "-",
            Default::Name("auto"),
            "each run's global error, reported in the summary columns dv_err_est_deg, spin_rate_final_err_est, angmom_drift_err_est and acted on (run.redo): \"auto\" carries it beside the run where the run can (sdirk2 and sdirk3 with step = \"auto\", exact descents, the nodes on the bobbin by the law, no dynamic reel: each step takes the error through its own stages, linearised, and adds the local error of the step before from a quadrature of its accelerations; 1.02-1.47x the run's time on 14 new scenes, median 1.14) and elsewhere none at a fixed step (it asks for no accuracy), none at adaptive steps unless the blade whips (summary whip_index over 1: then against companions, \"when_whipping\"); \"on\" (true) carries it where it can and elsewhere also integrates the run at tighter settings, its companions; \"companions\" does that for every run (a fixed step: at a half and at a quarter of the step, 6 times the run's steps; adaptive steps: at a tenth of integrator.tolerance, with sdirk3 for sdirk2, 2.0-4.1x the run's CPU time) and reports the difference; \"off\" (false) none (left out of the resolved scenario)",
        )
        .no_column();
        redo: bool => Key::new(
            ValueKind::Boolean,
            "-",
            Default::Bool(true),
            "with run.error_estimate and adaptive steps: a run whose estimated dv error is over 10x integrator.tolerance is integrated again at the tolerance that would bring it to half the asked one (its error taken to fall with slope 0.8), at most 8^error_order times tighter (predicted to cost 8x the first run; 64x for sdirk2) and not under 1e-10; its results are the redo's (summary column tolerance_run). A run that still misses ends \"inaccurate\", one whose error fell at a slope under 0.5 \"unresolved\" (the motion is not reproducible); false: no redo, a miss ends \"inaccurate\" (left out of the resolved scenario without run.error_estimate)",
        )
        .no_column();
        energy_account: bool => Key::new(
            ValueKind::Boolean,
            "-",
            Default::Bool(false),
            "also integrate the work of the bobbin's drive (or a dynamic reel's torque), of the links' damping and of the forces without a potential, with the motion, and book the energy's jumps at descents: summary columns energy_drift_max, drive_work, damping_work, forces_work, energy_event_jumps (about 1.4-1.5x the run's CPU time with RK4; left out of the resolved scenario when false)",
        )
        .no_column();
    }
}

/// `run.energy_account`, refused where the account has no balance to
/// close. Left out of the resolved scenario when false.
pub(super) fn energy_account(
    ck: &Checker<'_>,
    raw: &mut RawRun,
    model: &Model,
) -> Result<bool, ScenarioError> {
    let on = ck.flag(&RawRun::energy_account, &mut raw.energy_account)?;
    if !on {
        raw.energy_account = None;
        return Ok(false);
    }
    if model.thread.boundary == Boundary::Chord {
        return Err(ck.fail(
            RawRun::energy_account.path,
            "with thread.boundary = \"chord\": the drive's work through the chord link is not booked; use \"tangent\"",
        ));
    }
    if model
        .spacecraft
        .as_ref()
        .is_some_and(|sc| sc.torque.is_some())
    {
        return Err(ck.fail(
            RawRun::energy_account.path,
            "with spacecraft.torque: the control torque's work on the body is not booked",
        ));
    }
    if let Some(sc) = &model.spacecraft
        && sc.terms != FrameTerms::ALL
    {
        return Err(ck.fail(
            RawRun::energy_account.path,
            "with a rotating-frame term switched off (spacecraft.centrifugal, coriolis, euler): the motion is then not a body's in a rotating frame, and its energy has no balance",
        ));
    }
    Ok(true)
}

/// `run.release`, which needs an end time.
pub(super) fn release(
    ck: &Checker<'_>,
    raw: &mut RawRun,
    end_time: Option<Real>,
) -> Result<bool, ScenarioError> {
    let release = ck.flag(&RawRun::release, &mut raw.release)?;
    if release && end_time.is_none() {
        return Err(ck.fail(
            RawRun::release.path,
            "needs a run.end_time: the released thread flies on after full deployment",
        ));
    }
    Ok(release)
}

/// `run.error_estimate`: how a run of `model` with `steps` and `stepping`
/// (sampled every `sample_interval` [s]) estimates its error, if it does.
/// Left out of the resolved scenario where there is none, so that the runs
/// without it keep their ids.
pub(super) fn error_estimate(
    ck: &Checker<'_>,
    raw: &mut RawRun,
    model: &Model,
    (steps, stepping): (&StepPlan, &Stepping),
    sample_interval: Real,
) -> Result<Option<EstimateMethod>, ScenarioError> {
    let setting = ck.choice(&RawRun::error_estimate, &mut raw.error_estimate)?;
    let method = EstimateMethod::of(setting, model, (steps, stepping), sample_interval);
    if method.is_none() {
        raw.error_estimate = None;
    }
    Ok(method)
}

/// `run.redo`: whether a run whose error estimate misses its tolerance is
/// integrated again at a tighter one. Left out of the resolved scenario
/// without the estimate, which it needs.
pub(super) fn redo(
    ck: &Checker<'_>,
    raw: &mut RawRun,
    estimated: bool,
) -> Result<bool, ScenarioError> {
    let redo = ck.flag(&RawRun::redo, &mut raw.redo)?;
    if !estimated {
        raw.redo = None;
    }
    Ok(redo && estimated)
}

/// When the run ends [s], and whether that is the full deployment; the
/// reason why not, when it would never end.
pub(super) fn end(
    model: &Model,
    end_time: Option<Real>,
    release: bool,
) -> Result<(Real, bool), &'static str> {
    match (model.full_deployment_time(), end_time) {
        (_, Some(e)) if release => Ok((e, false)),
        (Some(f), Some(e)) if f <= e => Ok((f, true)),
        (_, Some(e)) => Ok((e, false)),
        (Some(f), None) => Ok((f, true)),
        (None, None) => Err("is required when the bobbin never pays the whole thread out"),
    }
}

/// `run.max_node_steps`, and the refusal of a run planned past it (`auto`:
/// the step is `integrator.step = "auto"`'s).
pub(super) fn node_step_limit(
    ck: &Checker<'_>,
    raw: &mut RawRun,
    plan: &RunPlan,
    auto: bool,
    nodes: usize,
) -> Result<Real, ScenarioError> {
    let limit = ck.number(&RawRun::max_node_steps, &mut raw.max_node_steps)?;
    let steps = plan.expected_steps(0.0);
    let step = plan.step();
    if steps == 0 {
        // a step given longer than the whole run is the step's doing; an
        // auto step is at most a sample interval, and the run shorter
        let key = if auto {
            RawRun::end_time.path
        } else {
            "integrator.step"
        };
        return Err(ck.fail(
            key,
            format!(
                "the run would end at {:e} s, before its first step of {step:e} s is a billionth done",
                plan.end_time
            ),
        ));
    }
    // a step below the spacing of f64 times at the end would not advance the
    // time: the run would never end
    let spacing = plan.end_time.next_up() - plan.end_time;
    if step < 16.0 * spacing {
        if auto && step >= plan.end_time {
            // the auto step is the whole run: the end time is what is too short
            return Err(ck.fail(
                RawRun::end_time.path,
                format!(
                    "{:e} s is too short for f64 times to resolve a step within it (their \
                     spacing there is {spacing:e} s): the run would never end",
                    plan.end_time
                ),
            ));
        }
        let what = match (auto, &plan.steps) {
            (false, _) => format!("{step:e} s"),
            (true, StepPlan::Fixed { .. }) => format!(
                "the auto step, {step:e} s (rk4's: 0.8 x its stability bound, fitted to the sample \
                 interval, which the scene makes that short),"
            ),
            (true, StepPlan::Adaptive { .. }) => format!(
                "the first adaptive step, {step:e} s (the smallest of the sample interval, 0.05 rad \
                 of the fastest turn and 1 % of l0 paid out),"
            ),
        };
        return Err(ck.fail(
            "integrator.step",
            format!(
                "{what} is below what f64 times resolve at the end of the run ({spacing:e} s at \
                 {:e} s): the run would never end",
                plan.end_time
            ),
        ));
    }
    let node_steps = steps as Real * nodes as Real;
    if node_steps > limit {
        // an auto step is at most a sample interval: with a step a sample,
        // the interval may be what makes the steps many
        let by_samples = auto
            && matches!(
                plan.steps,
                StepPlan::Fixed {
                    sample_every: 1,
                    ..
                }
            );
        return Err(ck.fail(
            RawRun::max_node_steps.path,
            format!(
                "the run is {steps} steps of {:e} s over {:e} s with {nodes} nodes: {node_steps:.2e} \
                 node-steps, over the limit {limit:e} (about {:.0} CPU-hours at 50 ns per \
                 node-step); use {}integrator.method = \"sdirk2\", a lower thread.stiffness, a \
                 run.end_time, or raise run.max_node_steps",
                plan.step(),
                plan.end_time,
                node_steps * 50e-9 / 3600.0,
                if by_samples {
                    "a larger output.sample_interval (each step is a sample here: a step is at \
                     most one sample interval), "
                } else {
                    ""
                }
            ),
        ));
    }
    Ok(limit)
}
