//! `[integrator]`: the method, its step and how the descent events and the
//! nodes on the bobbin are treated (MODEL.md §7).

use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize};

use super::keys::{Default, Key, POSITIVE, ValueKind, choice, scenario_table};
use super::{Checker, ScenarioError};
use crate::integrate::{
    BobbinNodes, DescentEvents, ErrorNorm, LOCAL_ERROR_DIVISOR, Method, MethodKind, NewtonSettings,
    Stepping,
};
use crate::math::Real;
use crate::model::stability::StabilityBounds;
use crate::model::{Boundary, Model};
use crate::names::{Named, deserialize_named};
use crate::run::StepPlan;

/// `integrator.newton_tolerance` at a fixed step, and its floor at adaptive
/// steps. The straight free thread of
/// MODEL.md §10 carries no tension, and a compressed linear link buckles: at
/// 1e-12 a stage's residual stretch (1e-12·L ≈ 5e-12 m, 0.05 N at c = 1e10 N/m)
/// was enough to move the paper's free-unwinding blade 3.8e-4 m off its line
/// over the deployment; at 1e-14 it stays within 5e-10 m, for the same
/// iteration count (Newton converges quadratically: 2.006 vs 2.008 a stage).
pub const FIXED_STEP_NEWTON_TOLERANCE: Real = 1e-14;

/// `integrator.newton_tolerance` at adaptive steps, as a fraction of the
/// local tolerance (`integrator.tolerance / 100`), within
/// [[`FIXED_STEP_NEWTON_TOLERANCE`], [`MAX_NEWTON_TOLERANCE`]]: 1e-10 at the
/// default tolerance. Measured on the paper's heliogyro at n = 1000 (Newton
/// tolerance: iterations a stage, steps): 1e-14: 3.93, 6 882; 1e-10: 2.90,
/// 6 887; 1e-9: 2.90, 7 120 (23 rejected); 1e-8 (a hundredth of the local
/// tolerance, where Hairer and Wanner's κ would put it): 3.24, 8 264 (229
/// rejected, nearly all Newton failures after descents, where the boundary
/// link is microns long), the mean lag within 1e-4° of the others.
pub const NEWTON_KAPPA: Real = 1e-4;

/// The loosest `integrator.newton_tolerance` an adaptive run derives
/// ([`NEWTON_KAPPA`]): looser, the short boundary link's iteration fails
/// more often than it saves.
pub const MAX_NEWTON_TOLERANCE: Real = 1e-10;

/// `integrator.newton_tolerance` when not given: at adaptive steps of
/// `tolerance` ([`NEWTON_KAPPA`] of its local tolerance, within bounds),
/// else [`FIXED_STEP_NEWTON_TOLERANCE`].
pub fn derived_newton_tolerance(adaptive_tolerance: Option<Real>) -> Real {
    match adaptive_tolerance {
        Some(tolerance) if tolerance > 0.0 && tolerance.is_finite() => (NEWTON_KAPPA * tolerance
            / LOCAL_ERROR_DIVISOR)
            .clamp(FIXED_STEP_NEWTON_TOLERANCE, MAX_NEWTON_TOLERANCE),
        _ => FIXED_STEP_NEWTON_TOLERANCE,
    }
}

/// `integrator.tolerance` by default: the global error asked of an adaptive
/// run, Δυ's RMS error in rad (each step's local error held to a hundredth
/// of it, [`LOCAL_ERROR_DIVISOR`]). On `paper-stiffness` at c = 1e9 it
/// lands within 0.0057° (sdirk2) and 0.0053° (sdirk3) of RK4 (README,
/// "Choosing speed or accuracy"), under the 0.01° asked of the default;
/// 1e-4 rad is 0.0057°.
pub const DEFAULT_TOLERANCE: Real = 1e-4;

scenario_table! {
    /// `[integrator]`.
    RawIntegrator = "integrator" {
        method: RawMethod => Key::new(
            choice::<RawMethod>(),
            "-",
            Default::Name("rk4"),
            "auto: sdirk2 at integrator.tolerance, run again from the start with rk4 at its stable step (with the same descent_events and bobbin_nodes) once sdirk2's Newton iterations pass twice the steps rk4 takes for the whole run (summary column method_run: the one that ran); rk4: the paper's classic RK4, stable only under a step bound that shrinks with sqrt(c); sdirk2: two-stage L-stable SDIRK (order 2), Newton on the block-tridiagonal chain, no stability bound; sdirk3: Alexander's three-stage L-stable SDIRK (order 3), solved like sdirk2",
        );
        step: RawStep => Key::new(
            ValueKind::SecondsOrAuto,
            "s",
            Default::Name("auto"),
            "fixed step, or \"auto\": rk4, 0.8 x its stability bound, fitted to the sample interval; sdirk2 and sdirk3, steps chosen by the local error estimate against integrator.tolerance, starting at the smaller of 0.05 rad of bobbin or body turn and 1 % of l0 paid out",
        );
        tolerance: f64 => Key::new(
            POSITIVE,
            "1",
            Default::Number(DEFAULT_TOLERANCE),
            "sdirk2 and sdirk3 with step = \"auto\": the global error asked of the run, about the RMS error of dv(t) in rad (measured 0.04 to 4.0 x it: paper-stiffness from 1e-2 to 1e-8, three other scenes from 1e-2 to 1e-6; run.error_estimate reports a run's own): each step's local error estimate (embedded pair, filtered through the iteration matrix) is held to a hundredth of this x max(scale, |value|), the scales being L for the node positions and Omega0 for the spin rate; samples are interpolated (quintic Hermite) between steps (dropped for rk4 or a fixed step)",
        );
        error_norm: ErrorNorm => Key::new(
            choice::<ErrorNorm>(),
            "-",
            Default::Name("positions"),
            "sdirk2 and sdirk3 with step = \"auto\": what integrator.tolerance holds. positions: the node positions and the spin rate (above); thread_angular_momentum (needs [spacecraft]): also the blades' angular momentum about the spin axis, N*sum m*(rho x u)_z linearised in the filtered local error, to tolerance/100 x (J*|Omega| + N*sum m*|rho|*|u|) (at least J x the spin rate's scale): it counts each node's velocity error across the blade by its mass and distance from the axis (the positions do not bound it where a heavy tip carries the angular momentum; the stiff links' axial vibration does not count). Dropped for rk4 or a fixed step",
        );
        allow_unstable: bool => Key::new(
            ValueKind::Boolean,
            "-",
            Default::Bool(false),
            "run a step above the RK4 stability bound instead of refusing it",
        );
        descent_events: DescentEvents => Key::new(
            choice::<DescentEvents>(),
            "-",
            Default::Derived("rk4: \"end_of_step\"; sdirk2, sdirk3: \"exact\""),
            "end_of_step: the groups are decided at the end of each step (the reference); exact: a step is split at each node's descent time",
        );
        bobbin_nodes: BobbinNodes => Key::new(
            choice::<BobbinNodes>(),
            "-",
            Default::Derived("rk4: \"integrated\"; sdirk2, sdirk3: \"law\""),
            "integrated: the on-bobbin accelerations (2) are integrated like any others (MODEL.md); law: also reset to the law's position and velocity after each step (a 2nd-order method's phase lag on the circle otherwise kicks each node as it leaves)",
        );
        newton_tolerance: f64 => Key::new(
            POSITIVE,
            "1",
            Default::Derived("adaptive steps: 1e-4 x integrator.tolerance / 100, within [1e-14, 1e-10] (1e-10 at the default tolerance); a fixed step: 1e-14"),
            "sdirk2, sdirk3: a stage has converged when Newton's last update moved no node by more than this x L (and the spin rate by no more than this x its scale, Omega0), and the updates' contraction says what is left is within it too",
        );
        newton_max_iterations: i64 => Key::new(
            ValueKind::Integer { min: 1, max: 100 },
            "-",
            Default::Integer(20),
            "sdirk2, sdirk3: Newton iterations per stage before the step is retried shorter (at adaptive steps a quarter of it, down to 1e-12 of the run; at a fixed step as two halves, 10 times at most; then the run ends as diverged)",
        );
    }
}

/// `integrator.method` as written: a method, or `"auto"`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RawMethod {
    /// [`AUTO_IMPLICIT`] under a work budget, giving way to RK4 at its
    /// stable step where it spends it (`Scenario::rk4_alternative`).
    Auto,
    Given(MethodKind),
}

/// The implicit method `integrator.method = "auto"` runs first: sdirk2,
/// the faster of the two at the default tolerance on the paper's case
/// (0.027 s against sdirk3's 0.034 s, for 0.0057° and 0.0053° RMS of
/// Δυ(t); README, "Choosing speed or accuracy").
pub const AUTO_IMPLICIT: MethodKind = MethodKind::Sdirk2;

const AUTO: &str = "auto";

/// "auto", then the methods' names.
const METHOD_NAMES: [&str; MethodKind::NAMES.len() + 1] = {
    let mut names = [AUTO; MethodKind::NAMES.len() + 1];
    let mut i = 0;
    while i < MethodKind::NAMES.len() {
        names[i + 1] = MethodKind::NAMES[i];
        i += 1;
    }
    names
};

impl Named for RawMethod {
    const NAMES: &'static [&'static str] = &METHOD_NAMES;
    fn name(self) -> &'static str {
        match self {
            RawMethod::Auto => AUTO,
            RawMethod::Given(kind) => kind.name(),
        }
    }
    fn from_name(name: &str) -> Option<RawMethod> {
        match name {
            AUTO => Some(RawMethod::Auto),
            _ => MethodKind::from_name(name).map(RawMethod::Given),
        }
    }
}

impl Serialize for RawMethod {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for RawMethod {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        deserialize_named(d)
    }
}

/// `integrator.step`: seconds, or the string `"auto"`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RawStep {
    Auto,
    Seconds(f64),
}

impl Serialize for RawStep {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RawStep::Auto => s.serialize_str("auto"),
            RawStep::Seconds(v) => s.serialize_f64(*v),
        }
    }
}

impl<'de> Deserialize<'de> for RawStep {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct StepVisitor;
        impl Visitor<'_> for StepVisitor {
            type Value = RawStep;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a step in seconds or \"auto\"")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<RawStep, E> {
                Ok(RawStep::Seconds(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<RawStep, E> {
                Ok(RawStep::Seconds(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<RawStep, E> {
                Ok(RawStep::Seconds(v as f64))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<RawStep, E> {
                if v == "auto" {
                    Ok(RawStep::Auto)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(StepVisitor)
    }
}

/// How `integrator.step` was given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepChoice {
    /// Picked by the method's rule.
    Auto,
    /// Given [s].
    Seconds(Real),
}

/// What `[integrator]` decides.
pub(super) struct Integration {
    pub stepping: Stepping,
    pub choice: StepChoice,
    pub allow_unstable: bool,
    pub steps: StepPlan,
}

/// The method of `[integrator]` (its Newton settings for `sdirk2`; the
/// Newton keys are dropped from the resolved form for `rk4`, which has none).
fn method(ck: &Checker<'_>, raw: &mut RawIntegrator) -> Result<Method, ScenarioError> {
    let kind = match ck.choice(&RawIntegrator::method, &mut raw.method)? {
        RawMethod::Auto => AUTO_IMPLICIT,
        RawMethod::Given(kind) => kind,
    };
    Ok(match kind {
        MethodKind::Rk4 => {
            ck.unused_number(&RawIntegrator::newton_tolerance, &mut raw.newton_tolerance)?;
            ck.unused_integer(
                &RawIntegrator::newton_max_iterations,
                &mut raw.newton_max_iterations,
            )?;
            Method::Rk4
        }
        kind @ (MethodKind::Sdirk2 | MethodKind::Sdirk3) => {
            let max_iterations = ck.integer(
                &RawIntegrator::newton_max_iterations,
                &mut raw.newton_max_iterations,
            )?;
            let adaptive = matches!(raw.step, None | Some(RawStep::Auto));
            let derived = derived_newton_tolerance(
                adaptive.then(|| raw.tolerance.unwrap_or(DEFAULT_TOLERANCE)),
            );
            let tolerance = ck.number_or(
                &RawIntegrator::newton_tolerance,
                &mut raw.newton_tolerance,
                derived,
            )?;
            if tolerance < 1e-15 {
                return Err(ck.fail(
                    RawIntegrator::newton_tolerance.path,
                    format!(
                        "{tolerance:e} is below the round-off of the positions (1e-15 x L); \
                         the iteration could never meet it"
                    ),
                ));
            }
            Method::Implicit {
                kind,
                newton: NewtonSettings {
                    tolerance,
                    max_iterations: max_iterations as u32,
                },
            }
        }
    })
}

/// The integration of `model` (stability `bounds`) sampled every
/// `sample_interval` [s] to `end_time` [s].
pub(super) fn validate(
    ck: &Checker<'_>,
    raw: &mut RawIntegrator,
    model: &Model,
    bounds: &StabilityBounds,
    sample_interval: Real,
    end_time: Real,
) -> Result<Integration, ScenarioError> {
    let method = method(ck, raw)?;
    let kind = method.kind();
    let implicit = kind.is_implicit();
    if implicit && model.thread.boundary == Boundary::Chord {
        return Err(ck.fail(
            "thread.boundary",
            format!(
                "\"chord\" with integrator.method = \"{}\": the chord link starts at \
                 2r*sin(dphi/2) = {:e} m against its rest length l0 = {:e} m, a stage equation \
                 the implicit methods' Newton iteration cannot solve; use integrator.method = \"rk4\"",
                raw.method.map_or(kind.name(), RawMethod::name),
                2.0 * model.bobbin.radius * (0.5 * model.delta_phi).sin().abs(),
                model.l0
            ),
        ));
    }
    if model.bobbin.law.reel().is_some() {
        dynamic_reel(ck, model)?;
    }
    let descent_events = *raw.descent_events.get_or_insert(if implicit {
        DescentEvents::Exact
    } else {
        DescentEvents::EndOfStep
    });
    let bobbin_nodes = *raw.bobbin_nodes.get_or_insert(if implicit {
        BobbinNodes::Law
    } else {
        BobbinNodes::Integrated
    });
    let allow_unstable = ck.flag(&RawIntegrator::allow_unstable, &mut raw.allow_unstable)?;
    let choice = match raw.step.unwrap_or(RawStep::Auto) {
        RawStep::Auto => StepChoice::Auto,
        RawStep::Seconds(_) if raw.method == Some(RawMethod::Auto) => {
            return Err(ck.fail(
                RawIntegrator::step.path,
                "is given with integrator.method = \"auto\", which chooses the steps too \
                 (sdirk2's at integrator.tolerance, or RK4's stable step); leave it out, or \
                 name the method to run at this step",
            ));
        }
        RawStep::Seconds(h) => {
            StepChoice::Seconds(ck.in_range(POSITIVE, RawIntegrator::step.path, h)?)
        }
    };
    if let (StepChoice::Auto, Method::Implicit { kind, newton }) = (choice, method)
        && let Some(error_order) = kind.error_order()
    {
        let tolerance = ck.number(&RawIntegrator::tolerance, &mut raw.tolerance)?;
        let newton = newton.tolerance;
        let local = tolerance / LOCAL_ERROR_DIVISOR;
        if local < 100.0 * newton {
            return Err(ck.fail(
                RawIntegrator::tolerance.path,
                format!(
                    "{tolerance:e} holds each step's local error to {local:.2e}, within a \
                     hundredfold of integrator.newton_tolerance ({newton:e}): each stage is only \
                     solved to newton_tolerance x L, and the error estimate would measure that \
                     instead of the step's error; lower newton_tolerance, or ask for at least \
                     {:e}",
                    100.0 * newton * LOCAL_ERROR_DIVISOR
                ),
            ));
        }
        if tolerance >= 0.1 {
            return Err(ck.fail(
                RawIntegrator::tolerance.path,
                format!(
                    "{tolerance:e} asks for dv(t) within a tenth of a radian (5.7 deg) or \
                     worse: no accuracy is left to control"
                ),
            ));
        }
        let norm = ck.choice(&RawIntegrator::error_norm, &mut raw.error_norm)?;
        if norm == ErrorNorm::ThreadAngularMomentum && model.spacecraft.is_none() {
            return Err(ck.fail(
                RawIntegrator::error_norm.path,
                "\"thread_angular_momentum\" needs a [spacecraft]: without a spin axis the \
                 blades have no angular momentum to hold; use \"positions\"",
            ));
        }
        raw.step = Some(RawStep::Auto);
        return Ok(Integration {
            stepping: Stepping {
                method,
                descent_events,
                bobbin_nodes,
            },
            choice,
            allow_unstable,
            steps: StepPlan::adaptive(
                model,
                error_order,
                tolerance,
                norm,
                sample_interval,
                end_time,
            ),
        });
    }
    ck.unused_number(&RawIntegrator::tolerance, &mut raw.tolerance)?;
    raw.error_norm = None;
    // (an implicit method's auto step is adaptive: returned above)
    let step = match (choice, kind.properties().stability_bound) {
        (StepChoice::Auto, _) => bounds.auto_step(sample_interval),
        (StepChoice::Seconds(h), true) => {
            if h > bounds.rk4_step && !allow_unstable {
                return Err(ck.fail(
                    RawIntegrator::step.path,
                    format!(
                        "{h:e} s exceeds the RK4 stability bound {:e} s (c = {:e} N/m, \
                         d = {:e} N*s/m, m_min = {:e} kg); use step = \"auto\", a smaller step, \
                         integrator.method = \"sdirk2\", or integrator.allow_unstable = true",
                        bounds.rk4_step, model.thread.stiffness, model.thread.damping, bounds.m_min
                    ),
                ));
            }
            h
        }
        (StepChoice::Seconds(h), false) => h,
    };
    raw.step = Some(RawStep::Seconds(step));
    Ok(Integration {
        stepping: Stepping {
            method,
            descent_events,
            bobbin_nodes,
        },
        choice,
        allow_unstable,
        steps: StepPlan::fixed(step, sample_interval),
    })
}

/// What a dynamic reel (`bobbin.law = "dynamic"`) needs of the
/// integration: the tangent link (whose reaction on the reel is derived).
fn dynamic_reel(ck: &Checker<'_>, model: &Model) -> Result<(), ScenarioError> {
    let why = "with bobbin.law = \"dynamic\"";
    if model.thread.boundary == Boundary::Chord {
        return Err(ck.fail(
            "thread.boundary",
            format!("\"chord\" {why}: the reel's reaction is derived for the tangent link; use \"tangent\""),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newton_tolerance_follows_the_local_tolerance_within_its_bounds() {
        // 1e-4 of the local tolerance (tolerance / 100): the default 1e-4 gives 1e-10
        let at = |tolerance: Real| derived_newton_tolerance(Some(tolerance));
        assert!((at(1e-6) / 1e-12 - 1.0).abs() < 1e-12);
        assert_eq!(at(DEFAULT_TOLERANCE), MAX_NEWTON_TOLERANCE);
        // looser tolerances stop at the cap, tighter ones at the fixed step's floor
        assert_eq!(at(1e-2), MAX_NEWTON_TOLERANCE);
        assert_eq!(at(1e-12), FIXED_STEP_NEWTON_TOLERANCE);
        // a fixed step, or a tolerance the validator will refuse, keeps the fixed step's
        assert_eq!(derived_newton_tolerance(None), FIXED_STEP_NEWTON_TOLERANCE);
        assert_eq!(at(-1.0), FIXED_STEP_NEWTON_TOLERANCE);
        assert_eq!(at(Real::NAN), FIXED_STEP_NEWTON_TOLERANCE);
    }
}
