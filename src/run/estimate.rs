//! A run's own global error, estimated (`run.error_estimate`): the run is
//! integrated again at tighter settings, its companions, and the difference
//! of what users read off the run and each companion is an estimate, scaled
//! by how much the companion is expected to cut the error (Richardson's
//! argument); the largest of them is the run's.

use crate::integrate::{BobbinNodes, DescentEvents, Method, MethodKind, NewtonSettings, Stepping};
use crate::math::Real;
use crate::model::Model;
use crate::model::metrics::{angle_stats, compare_series};
use crate::names::Named;
use crate::run::plan::StepPlan;
use crate::run::record::{MetricsSettings, RunRecord};
use crate::run::{Outcome, Status};

/// What `run.error_estimate` asks for: a name, or `true` (`"on"`) or
/// `false` (`"off"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EstimateSetting {
    /// The error carried beside the run where the run can carry it
    /// ([`EstimateMethod::can_carry`]); elsewhere none, unless the blade
    /// whips ([`EstimateMethod::WhenWhipping`]).
    Auto,
    /// Carried where the run can carry it, against companions elsewhere.
    On,
    /// Against companions, whatever the run.
    Companions,
    /// None.
    Off,
}

impl Named for EstimateSetting {
    const NAMES: &'static [&'static str] = &["auto", "on", "companions", "off"];
    fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
    fn from_name(name: &str) -> Option<EstimateSetting> {
        use EstimateSetting::*;
        [Auto, On, Companions, Off]
            .into_iter()
            .find(|s| s.name() == name)
    }
}

impl serde::Serialize for EstimateSetting {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for EstimateSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = EstimateSetting;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "one of {:?}, true or false", EstimateSetting::NAMES)
            }
            fn visit_bool<E: serde::de::Error>(self, on: bool) -> Result<EstimateSetting, E> {
                Ok(if on {
                    EstimateSetting::On
                } else {
                    EstimateSetting::Off
                })
            }
            fn visit_str<E: serde::de::Error>(self, name: &str) -> Result<EstimateSetting, E> {
                EstimateSetting::from_name(name)
                    .ok_or_else(|| E::unknown_variant(name, EstimateSetting::NAMES))
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// How a run's global error is estimated (`run.error_estimate`).
#[derive(Debug, Clone, PartialEq)]
pub enum EstimateMethod {
    /// Carried beside the run ([`crate::model::state::StateError`]).
    Carried,
    /// Against the run integrated again at these tighter settings.
    Companions(Vec<Companion>),
    /// None, unless the blade whips (`whip_index` over 1): then against
    /// companions. Where adaptive steps cannot carry the error (a dynamic
    /// reel, end-of-step descents, the nodes on the bobbin integrated), a
    /// whipping blade's run is not reproducible and must not end
    /// `completed` unexamined: `spin-deploy-brake` with its brake halved
    /// (`whip_index` 1.25) did, where its companions find it `unresolved`.
    WhenWhipping,
}

impl EstimateMethod {
    /// As `setting` asks, for a run of `model` with `steps` and `stepping`
    /// sampled every `sample_interval` [s] (`None`: no estimate).
    pub fn of(
        setting: EstimateSetting,
        model: &Model,
        (steps, stepping): (&StepPlan, &Stepping),
        sample_interval: Real,
    ) -> Option<EstimateMethod> {
        let carried = EstimateMethod::can_carry(model, steps, stepping);
        let companions =
            || EstimateMethod::Companions(Companion::of(steps, stepping, sample_interval));
        let adaptive = matches!(steps, StepPlan::Adaptive { .. });
        match setting {
            EstimateSetting::Off => None,
            EstimateSetting::Auto if carried => Some(EstimateMethod::Carried),
            EstimateSetting::Auto => adaptive.then_some(EstimateMethod::WhenWhipping),
            EstimateSetting::On if carried => Some(EstimateMethod::Carried),
            EstimateSetting::On | EstimateSetting::Companions => Some(companions()),
        }
    }

    /// Whether a run can carry its global error beside it: an implicit
    /// method's adaptive steps (whose samples are interpolated), each to
    /// an exact descent, with the nodes on the bobbin where the law puts
    /// them (they have no error) and no dynamic reel (whose border the
    /// carriage does not take).
    pub fn can_carry(model: &Model, steps: &StepPlan, stepping: &Stepping) -> bool {
        matches!(steps, StepPlan::Adaptive { .. })
            && stepping.method.kind().is_implicit()
            && stepping.descent_events == DescentEvents::Exact
            && stepping.bobbin_nodes == BobbinNodes::Law
            && model.bobbin.law.reel().is_none()
    }

    /// The same method at `steps` and `stepping` (a redo's): its
    /// companions then at those.
    pub fn at(
        &self,
        steps: &StepPlan,
        stepping: &Stepping,
        sample_interval: Real,
    ) -> EstimateMethod {
        match self {
            EstimateMethod::Carried => EstimateMethod::Carried,
            EstimateMethod::WhenWhipping => EstimateMethod::WhenWhipping,
            EstimateMethod::Companions(_) => {
                EstimateMethod::Companions(Companion::of(steps, stepping, sample_interval))
            }
        }
    }

    /// Its name in the summary.
    pub fn name(&self) -> &'static str {
        match self {
            EstimateMethod::Carried => "carried",
            EstimateMethod::Companions(_) => "companions",
            EstimateMethod::WhenWhipping => "when_whipping",
        }
    }

    /// Its companions, run with every run (none when carried, or only
    /// when whipping).
    pub fn companions(&self) -> &[Companion] {
        match self {
            EstimateMethod::Carried | EstimateMethod::WhenWhipping => &[],
            EstimateMethod::Companions(companions) => companions,
        }
    }
}

/// An adaptive run's companion is run at the tolerance over this.
pub const TOLERANCE_DIVISOR: Real = 10.0;

/// The companion's Newton tolerance is at most its local tolerance over this
/// (the factor a run's local tolerance is refused under).
pub const NEWTON_MARGIN: Real = 100.0;

/// The tighter setting a run's global error is estimated against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Companion {
    /// Its steps: a fraction of the fixed step, or a tenth of the tolerance.
    pub steps: StepPlan,
    /// Its method: the run's (sdirk3 for an adaptive sdirk2 run), with a
    /// Newton tolerance that stays under its tolerance.
    pub stepping: Stepping,
    /// The companion's global error over the run's, as expected: `f^p` at
    /// a fraction `f` of a fixed step (`p` the method's order; 1 with end-of-step
    /// descents, whose timing error is of the step's first order), and
    /// `1/10` at a tenth of the tolerance (the controller holds the error
    /// in proportion to the tolerance).
    pub error_ratio: Real,
}

/// The fractions of a fixed step its companions take: two, so that the run
/// and one companion cannot agree by coincidence. A single half step can:
/// on a long, coarse thread (1 km in 3 nodes, RK4 at its automatic 2 ms)
/// the run and its half-step companion both damp the links' fast mode
/// numerically (`|R(iωh)|` of RK4 0.984 a step at `ωh` = 1.04) and agree
/// on the final spin rate to 1.2e-5 rad/s while both are 2.1e-3 off; at a
/// quarter of the step the mode survives and the difference shows it.
pub const FIXED_STEP_FRACTIONS: [Real; 2] = [0.5, 0.25];

/// A run's Newton tolerance at `steps`: at most its local tolerance over
/// [`NEWTON_MARGIN`] (the factor a run's local tolerance is refused under),
/// so that each stage is solved well under the step's error.
pub fn newton_under(steps: &StepPlan, stepping: Stepping) -> Stepping {
    match (steps, stepping.method) {
        (StepPlan::Adaptive { scales, .. }, Method::Implicit { kind, newton }) => Stepping {
            method: Method::Implicit {
                kind,
                newton: NewtonSettings {
                    tolerance: newton.tolerance.min(scales.local_tolerance / NEWTON_MARGIN),
                    ..newton
                },
            },
            ..stepping
        },
        _ => stepping,
    }
}

impl Companion {
    /// The companions of a run with `steps` and `stepping`, sampled every
    /// `sample_interval` [s] (on the same times): at the
    /// [`FIXED_STEP_FRACTIONS`] of a fixed step, at a tenth of an adaptive
    /// run's tolerance.
    pub fn of(steps: &StepPlan, stepping: &Stepping, sample_interval: Real) -> Vec<Companion> {
        match *steps {
            StepPlan::Fixed { step, .. } => {
                let order = match stepping.descent_events {
                    DescentEvents::EndOfStep => 1,
                    DescentEvents::Exact => stepping.method.kind().order(),
                };
                FIXED_STEP_FRACTIONS
                    .iter()
                    .map(|&fraction| Companion {
                        steps: StepPlan::fixed(fraction * step, sample_interval),
                        stepping: *stepping,
                        error_ratio: fraction.powi(order as i32),
                    })
                    .collect()
            }
            StepPlan::Adaptive {
                mut scales,
                error_order,
                initial_step,
                max_step,
                sample_interval,
            } => {
                scales = scales.tighter(TOLERANCE_DIVISOR);
                let mut stepping = *stepping;
                let mut error_order = error_order;
                if let Method::Implicit { kind, newton } = stepping.method {
                    let kind = companion_method(kind);
                    if let Some(order) = kind.error_order() {
                        error_order = order;
                    }
                    stepping.method = Method::Implicit { kind, newton };
                }
                let steps = StepPlan::Adaptive {
                    scales,
                    error_order,
                    initial_step,
                    max_step,
                    sample_interval,
                };
                vec![Companion {
                    steps,
                    stepping: newton_under(&steps, stepping),
                    error_ratio: 1.0 / TOLERANCE_DIVISOR,
                }]
            }
        }
    }

    /// What the setting is, in words (for messages).
    pub fn describe(&self) -> String {
        match self.steps {
            StepPlan::Fixed { step, .. } => format!("at the step {step:e} s"),
            StepPlan::Adaptive { scales, .. } => format!(
                "with {} at a tenth of the tolerance, {:e}",
                self.stepping.method.kind().name(),
                scales.tolerance
            ),
        }
    }
}

/// The method of an adaptive run's companion: sdirk3 for sdirk2. At a tenth
/// of the tolerance it has 0.15–0.33 of the error of sdirk2 at the
/// tolerance in `Δυ`, 0.02–0.12 in `Ω_final` (above the floor the two
/// share, see the README), and costs about what sdirk2
/// there costs, much less at tight tolerances: node-steps × stages × Newton
/// iterations at 1e-5 1.19e6, 2.06e5 and 6.15e5 against sdirk2's 1.06e6,
/// 2.90e5 and 8.10e5 (paper-stiffness at c = 1e9 and two validation
/// scenes); at 1e-7 on the 2 m scene 0.64 s against 17.6 s. A method is its
/// own companion otherwise.
fn companion_method(kind: MethodKind) -> MethodKind {
    match kind {
        MethodKind::Sdirk2 => MethodKind::Sdirk3,
        other => other,
    }
}

/// A run's global error, estimated from its companions: each value is the
/// largest over the companions of the difference from the companion over
/// `1 − error_ratio`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorEstimate {
    /// RMS over the samples of the error of `Δυ(t)` [deg].
    pub dv_rms_deg: Option<Real>,
    /// Error of the final spin rate `Ω` [rad/s].
    pub spin_rate_final: Option<Real>,
    /// Largest error over the samples of `(H − H(0) − Σ jumps)/|H(0)|`:
    /// of the run's angular-momentum drift, which is its own error in `H`.
    pub angmom_drift: Option<Real>,
}

impl ErrorEstimate {
    /// The estimate of the error of a run of `model` with record `run`
    /// from the global error it carried (none where it carried none): the
    /// difference of `Δυ` and `Ω` from those of its states less their
    /// errors; for `H`, without forces, the run's own drift, which is its
    /// error (the exact motion keeps `H − H(0) − Σ jumps` at 0), where a
    /// difference from the carried error would be the small difference of
    /// large terms (on the paper's heliogyro at n = 1000, 74 times the
    /// drift it is an estimate of); with forces, whose torque moves `H`,
    /// none.
    pub fn carried(model: &Model, run: &RunRecord) -> Option<ErrorEstimate> {
        let free = run.error_free.as_ref()?;
        Some(ErrorEstimate {
            dv_rms_deg: compare_series(&run.dv_deg, &free.dv_deg).map(|(rms, _, _)| rms),
            spin_rate_final: (run.last_spin.zip(free.last_spin_rate))
                .map(|((w, _), free)| (w - free).abs()),
            angmom_drift: run.angmom_drift_max.filter(|_| model.forces.is_empty()),
        })
    }

    /// The estimate of `run`'s error from its companions' records, each
    /// with the error ratio it is expected to bring.
    pub fn of(run: &RunRecord, companions: &[(RunRecord, Real)]) -> ErrorEstimate {
        let largest = |a: Option<Real>, b: Option<Real>| match (a, b) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        companions
            .iter()
            .map(|(companion, error_ratio)| {
                let scale = 1.0 / (1.0 - error_ratio);
                ErrorEstimate {
                    dv_rms_deg: compare_series(&run.dv_deg, &companion.dv_deg)
                        .map(|(rms, _, _)| rms * scale),
                    spin_rate_final: run
                        .last_spin
                        .zip(companion.last_spin)
                        .map(|((w, _), (wc, _))| (w - wc).abs() * scale),
                    angmom_drift: compare_series(&run.angmom_drift, &companion.angmom_drift)
                        .map(|(_, max, _)| max * scale),
                }
            })
            .reduce(|a, b| ErrorEstimate {
                dv_rms_deg: largest(a.dv_rms_deg, b.dv_rms_deg),
                spin_rate_final: largest(a.spin_rate_final, b.spin_rate_final),
                angmom_drift: largest(a.angmom_drift, b.angmom_drift),
            })
            .unwrap_or_default()
    }
}

/// What a user reads off one integration of a run as its results: those
/// whose spread over integrations at several settings says whether the run
/// is reproducible ([`Accuracy::spread`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quantities {
    /// Time reached [s]: the deployment time of a run to full deployment
    /// (a dynamic reel's depends on the motion).
    pub t_end: Real,
    /// Mean `Δυ` after the transient [deg].
    pub dv_mean_deg: Option<Real>,
    /// `Ω` at the end [rad/s].
    pub spin_rate_final: Option<Real>,
}

impl Quantities {
    /// The results of an integration with `record` that reached `t_end` [s].
    pub fn of(record: &RunRecord, t_end: Real, metrics: &MetricsSettings) -> Quantities {
        Quantities {
            t_end,
            dv_mean_deg: angle_stats(&record.dv_deg, metrics.amplitude_window, metrics.transient)
                .mean,
            spin_rate_final: record.last_spin.map(|(w, _)| w),
        }
    }

    /// The spread of each over `members`: the largest less the smallest
    /// (`None` where a member has none).
    pub fn spread(members: &[Quantities]) -> Quantities {
        fn range(values: impl Iterator<Item = Option<Real>>) -> Option<Real> {
            let values: Option<Vec<Real>> = values.collect();
            let values = values.filter(|v| !v.is_empty())?;
            let max = values.iter().copied().fold(Real::NEG_INFINITY, Real::max);
            let min = values.iter().copied().fold(Real::INFINITY, Real::min);
            Some(max - min)
        }
        Quantities {
            t_end: range(members.iter().map(|q| Some(q.t_end))).unwrap_or(0.0),
            dv_mean_deg: range(members.iter().map(|q| q.dv_mean_deg)),
            spin_rate_final: range(members.iter().map(|q| q.spin_rate_final)),
        }
    }
}

/// What the estimate came to: how its companions ran (up to the first that
/// did not complete) and, if they all completed, the estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateReport {
    /// The settings it was estimated against, and how each companion's run
    /// ended and what it cost.
    pub runs: Vec<(Companion, Outcome)>,
    /// The results of each companion that completed.
    pub results: Vec<Quantities>,
    /// The record of each companion that completed.
    pub records: Vec<RunRecord>,
    /// The estimate, when every companion completed.
    pub estimate: Option<ErrorEstimate>,
}

impl EstimateReport {
    /// The report of a run of `model` with `record` that carried its
    /// error (none where it carried none): no other integration, so no
    /// results of its own for the spreads (the states less their errors
    /// are no motion where the linearisation fails: on a whipping blade,
    /// 9.4 rad/s off a spin of 5.9).
    pub fn carried(model: &Model, record: &RunRecord) -> Option<EstimateReport> {
        record.error_free.as_ref()?;
        Some(EstimateReport {
            runs: Vec::new(),
            results: Vec::new(),
            records: Vec::new(),
            estimate: ErrorEstimate::carried(model, record),
        })
    }

    /// Why there is no estimate, when there is none.
    pub fn problem(&self) -> Option<String> {
        if self.estimate.is_some() {
            return None;
        }
        let (companion, outcome) = self.runs.last()?;
        Some(format!(
            "no error estimate: its run {} ended: {}",
            companion.describe(),
            outcome.termination.message()
        ))
    }

    /// The wall time of the companions' runs.
    pub fn wall(&self) -> std::time::Duration {
        self.runs.iter().map(|(_, outcome)| outcome.wall).sum()
    }

    /// The CPU time of the companions' runs.
    pub fn cpu(&self) -> std::time::Duration {
        self.runs.iter().map(|(_, outcome)| outcome.cpu).sum()
    }

    /// The estimated RMS error of `Δυ(t)` [rad], when there is one.
    pub fn dv_rms_rad(&self) -> Option<Real> {
        self.estimate
            .and_then(|e| e.dv_rms_deg)
            .map(Real::to_radians)
    }

    /// How the last companion run ended (the first that did not complete).
    pub fn last_termination(&self) -> Option<&crate::run::Termination> {
        self.runs.last().map(|(_, outcome)| &outcome.termination)
    }
}

/// An adaptive run has missed its tolerance when its estimated `Δυ` error
/// is over this many times `integrator.tolerance`: past the spread of the
/// tolerance's own promise (the RMS error of `Δυ(t)` measured at 0.04 to 4
/// times it) and of the estimate's (within 3x of the true error where it
/// was checked).
pub const MISSED_FACTOR: Real = 10.0;

/// A run that missed is integrated again (`run.redo`) at the tolerance that
/// brings its error to this fraction of the one asked, ...
pub const REDO_TARGET: Real = 0.5;

/// ... were its error to follow the tolerance with this slope: the least
/// measured for sdirk2 (0.8 to 1.0 from 1e-2 to 1e-8).
pub const REDO_SLOPE: Real = 0.8;

/// A redo is predicted (steps growing as `tolerance^(-1/error_order)`) to
/// cost at most this many times the first run: its tolerance is at most
/// `REDO_COST_CAP^error_order` times tighter (64x for sdirk2, 512x for
/// sdirk3). A run that needs more is probed instead ([`PROBE_RATIO`]).
pub const REDO_COST_CAP: Real = 8.0;

/// A redo or a probe is stopped once its Newton iterations pass this many
/// times the first run's: where the motion is not smooth the steps grow
/// faster than the prediction (a whipping blade's 9x at an 8x tighter
/// tolerance), and the first run is reported.
pub const REDO_BUDGET: Real = 16.0;

/// A run whose tolerance would have to be tightened past the cost cap (at
/// [`REDO_SLOPE`]) is probed at this much tighter a tolerance, without
/// outputs or an estimate of its own: how much closer it comes to the
/// estimate's companion is the slope its error falls at. Under
/// [`RESOLVED_SLOPE`] the run is unresolved; else it is redone at the
/// tolerance that slope (at most 1) says holds it, if that is within the cap.
pub const PROBE_RATIO: Real = 4.0;

/// The tightest tolerance a redo takes: its companion's Newton tolerance
/// (under a hundredth of its local tolerance, itself a hundredth of a tenth
/// of this) stays over the round-off of the positions, 1e-15 of `L`.
pub const TOLERANCE_FLOOR: Real = 1e-10;

/// An error that falls with the tolerance at a slope under this (over a
/// redo or a probe) is taken not to converge, whatever its level: the
/// motion is not reproducible, and the estimate (Richardson's argument: the
/// companion's error a tenth of the run's) not to be trusted. Measured on
/// new scenes: the estimates of converging runs fell at 0.44 to 1.27 (the
/// true errors at 0.67 and more), those of whipping blades at 0.08 to 0.24.
pub const RESOLVED_SLOPE: Real = 0.3;

/// What to do with a run that missed its tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RedoPlan {
    /// Integrate it again at this tolerance [rad], with outputs and estimate.
    Redo(Real),
    /// Probe it at this tolerance [rad]: the one that would hold it at
    /// [`REDO_SLOPE`] is past the cost cap.
    Probe(Real),
    /// Nothing: no tighter tolerance is left over [`TOLERANCE_FLOOR`].
    AtFloor,
}

/// The tolerance [rad] that brings the error `estimate` [rad] of a run at
/// `asked` [rad] to [`REDO_TARGET`] x `asked`, were the error to fall with
/// the tolerance at `slope` (not under [`TOLERANCE_FLOOR`]).
pub fn needed_tolerance(asked: Real, estimate: Real, slope: Real) -> Real {
    let ratio = (estimate / (REDO_TARGET * asked)).powf(1.0 / slope);
    (asked / ratio).max(TOLERANCE_FLOOR)
}

/// Whether a redo at `tolerance` [rad] of a run at `asked` [rad] is within
/// the cost cap, with steps whose local error is `O(h^error_order)`.
pub fn affordable(asked: Real, tolerance: Real, error_order: u32) -> bool {
    asked / tolerance <= REDO_COST_CAP.powi(error_order as i32)
}

/// What to do with a run at tolerance `asked` [rad] whose estimated error
/// `estimate` [rad] missed it, with steps whose local error is
/// `O(h^error_order)`: redo it where [`REDO_SLOPE`] says a redo within the
/// cost cap holds it, else probe it (a probe measures the slope).
pub fn redo_plan(asked: Real, estimate: Real, error_order: u32) -> RedoPlan {
    if asked <= TOLERANCE_FLOOR {
        return RedoPlan::AtFloor;
    }
    let needed = needed_tolerance(asked, estimate, REDO_SLOPE);
    if affordable(asked, needed, error_order) {
        RedoPlan::Redo(needed)
    } else {
        RedoPlan::Probe((asked / PROBE_RATIO).max(TOLERANCE_FLOOR))
    }
}

/// The slope of an error against the tolerance: `ln(before/after)` over
/// `ln(tolerance ratio)`.
pub fn slope(before: Real, after: Real, ratio: Real) -> Real {
    (before / after).ln() / ratio.ln()
}

/// What became of a run that missed its tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Redo {
    /// `run.redo = false`.
    Off,
    /// No tighter tolerance is left over [`TOLERANCE_FLOOR`].
    AtFloor,
    /// Redone at `tolerance` [rad], its estimate `estimate` [rad] if it
    /// has one.
    Redone {
        tolerance: Real,
        estimate: Option<Real>,
    },
    /// The redo or the probe at `tolerance` [rad] passed [`REDO_BUDGET`] at
    /// `t` [s], or did not complete (`t`: where it ended).
    Stopped { tolerance: Real, t: Real },
    /// Probed at `tolerance` [rad], the error fell at `slope`: unresolved
    /// (under [`RESOLVED_SLOPE`]), or `needed` [rad] past the cost cap.
    Probed {
        tolerance: Real,
        needed: Real,
        slope: Real,
    },
}

/// Whether a run holds the tolerance it asked for, as its error estimate
/// says, and what its results are worth: the status it gives a run that
/// reached its end, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Accuracy {
    /// Completed, inaccurate or unresolved.
    pub status: Status,
    /// What was found and done, in words (for the run's message), when the
    /// run missed its tolerance.
    pub note: Option<String>,
    /// The tolerance the reported integration held [rad]: the one asked,
    /// or a redo's (adaptive steps).
    pub tolerance_run: Option<Real>,
    /// The spread of the results over every integration of the run (the
    /// run, its companions, a redo with its companions, a probe), with its
    /// error estimate.
    pub spread: Option<Quantities>,
}

impl Accuracy {
    /// The accuracy of a run at `tolerance` (adaptive steps) that held it,
    /// or could not miss one: no estimate, or a fixed step.
    pub fn unjudged(tolerance: Option<Real>, spread: Option<Quantities>) -> Accuracy {
        Accuracy {
            status: Status::Completed,
            note: None,
            tolerance_run: tolerance,
            spread,
        }
    }

    /// The verdict on a run asked for `asked` [rad] whose estimate `first`
    /// [rad] missed it (over [`MISSED_FACTOR`] x `asked`), after `redo`.
    pub fn missed(asked: Real, first: Real, redo: Redo, spread: Option<Quantities>) -> Accuracy {
        let missed = format!(
            "the estimated dv error {first:.2e} rad was {:.0}x integrator.tolerance {asked:.1e}",
            first / asked
        );
        let unresolved = |how: String, slope: Real| {
            format!(
                "unresolved: {missed}; {how}, the error falling at a slope of {slope:.2} against \
                 the tolerance (under {RESOLVED_SLOPE}): the motion is not reproducible, nor the \
                 estimate to be trusted; read the *_spread columns"
            )
        };
        let (status, note, tolerance_run) = match redo {
            Redo::Off => (
                Status::Inaccurate,
                format!("inaccurate: {missed} (run.redo = false)"),
                asked,
            ),
            Redo::AtFloor => (
                Status::Inaccurate,
                format!(
                    "inaccurate: {missed}, and no tighter tolerance is left over {TOLERANCE_FLOOR:e}"
                ),
                asked,
            ),
            Redo::Stopped { tolerance, t } => (
                Status::Inaccurate,
                format!(
                    "inaccurate: {missed}; its run again at {tolerance:.1e} stopped at t = {t:.3} s \
                     (over {REDO_BUDGET}x the Newton iterations of the first, or not completed)"
                ),
                asked,
            ),
            Redo::Redone {
                tolerance,
                estimate: None,
            } => (
                Status::Inaccurate,
                format!(
                    "inaccurate: {missed}; redone at {tolerance:.1e}, whose estimate did not complete"
                ),
                tolerance,
            ),
            Redo::Redone {
                tolerance,
                estimate: Some(then),
            } => {
                let how = format!(
                    "redone at {tolerance:.1e}: {then:.2e} rad, {:.1}x",
                    then / asked
                );
                let slope = slope(first, then, asked / tolerance);
                if slope < RESOLVED_SLOPE {
                    (Status::Unresolved, unresolved(how, slope), tolerance)
                } else if then <= MISSED_FACTOR * asked {
                    (Status::Completed, format!("{missed}; {how}"), tolerance)
                } else {
                    (
                        Status::Inaccurate,
                        format!(
                            "inaccurate: {missed}; {how}, the error falling at a slope of \
                             {slope:.2}: the redo's cost cap ({REDO_COST_CAP}x) stopped it short"
                        ),
                        tolerance,
                    )
                }
            }
            Redo::Probed {
                tolerance,
                needed,
                slope,
            } => {
                let how = format!("probed at {tolerance:.1e}");
                if slope < RESOLVED_SLOPE {
                    (Status::Unresolved, unresolved(how, slope), asked)
                } else {
                    (
                        Status::Inaccurate,
                        format!(
                            "inaccurate: {missed}; holding it would take about {needed:.1e}, past \
                             the redo's cost cap ({REDO_COST_CAP}x the run); {how}, the error \
                             falls at a slope of {slope:.2}: run it at such a tolerance"
                        ),
                        asked,
                    )
                }
            }
        };
        Accuracy {
            status,
            note: Some(note),
            tolerance_run: Some(tolerance_run),
            spread,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::{BobbinNodes, ErrorNorm, ErrorScales, MethodKind};

    fn stepping(method: Method, descent_events: DescentEvents) -> Stepping {
        Stepping {
            method,
            descent_events,
            bobbin_nodes: BobbinNodes::Law,
        }
    }

    #[test]
    fn a_fixed_step_is_halved_and_quartered_on_the_same_samples_each_expected_to_cut_the_error_by_its_order()
     {
        let sdirk2 = Method::Implicit {
            kind: MethodKind::Sdirk2,
            newton: NewtonSettings {
                tolerance: 1e-14,
                max_iterations: 20,
            },
        };
        let run = StepPlan::fixed(1e-3, 0.01);
        let ratios = |c: Vec<Companion>| c.iter().map(|c| c.error_ratio).collect::<Vec<_>>();
        let c = Companion::of(&run, &stepping(sdirk2, DescentEvents::Exact), 0.01);
        assert_eq!(c[0].steps, StepPlan::fixed(5e-4, 0.01));
        assert_eq!(c[1].steps, StepPlan::fixed(2.5e-4, 0.01));
        assert_eq!(ratios(c), [0.25, 1.0 / 16.0]);
        let c = Companion::of(&run, &stepping(Method::Rk4, DescentEvents::Exact), 0.01);
        assert_eq!(ratios(c), [1.0 / 16.0, 1.0 / 256.0]);
        let c = Companion::of(&run, &stepping(Method::Rk4, DescentEvents::EndOfStep), 0.01);
        assert_eq!(ratios(c), [0.5, 0.25]);
    }

    #[test]
    fn an_adaptive_companion_holds_a_tenth_of_the_tolerance_with_newton_under_it() {
        let scales = ErrorScales {
            tolerance: 1e-8,
            local_tolerance: 1e-10,
            position: 1.0,
            spin_rate: 1.0,
            reel_angle: 0.0,
            norm: ErrorNorm::ThreadAngularMomentum,
        };
        let run = StepPlan::Adaptive {
            scales,
            error_order: 2,
            initial_step: 1e-3,
            max_step: 1.0,
            sample_interval: 0.01,
        };
        let method = Method::Implicit {
            kind: MethodKind::Sdirk3,
            newton: NewtonSettings {
                tolerance: 1e-12,
                max_iterations: 20,
            },
        };
        let [c] = Companion::of(&run, &stepping(method, DescentEvents::Exact), 0.01)[..] else {
            panic!("one companion")
        };
        let StepPlan::Adaptive { scales, .. } = c.steps else {
            panic!("an adaptive companion: {:?}", c.steps)
        };
        assert!((scales.tolerance / 1e-9 - 1.0).abs() < 1e-15);
        assert!((scales.local_tolerance / 1e-11 - 1.0).abs() < 1e-15);
        // the companion holds what the run holds
        assert_eq!(scales.norm, ErrorNorm::ThreadAngularMomentum);
        let Method::Implicit { newton, .. } = c.stepping.method else {
            panic!("an implicit companion")
        };
        // 1e-12 would be over a hundredth of the companion's local
        // tolerance, 1e-9 / LOCAL_ERROR_DIVISOR = 1e-11
        assert!((newton.tolerance / 1e-13 - 1.0).abs() < 1e-15);
        assert_eq!(c.error_ratio, 0.1);
    }

    #[test]
    fn the_estimate_is_the_difference_scaled_by_the_expected_ratio() {
        let record = |dv: Real, w: Real, drift: Real| RunRecord {
            dv_deg: vec![(0.0, 0.0), (1.0, dv), (2.0, -dv)],
            last_spin: Some((w, 0.0)),
            angmom_drift: vec![(0.0, 0.0), (1.0, drift), (2.0, 0.5 * drift)],
            ..RunRecord::default()
        };
        // a run whose errors are 2, 1e-3 and 4e-6, its companion's a quarter of them
        let run = record(2.0, 1.0 + 1e-3, 4e-6);
        let companion = record(0.5, 1.0 + 2.5e-4, 1e-6);
        let e = ErrorEstimate::of(&run, &[(companion.clone(), 0.25)]);
        let rms = (2.0 * 1.5f64.powi(2) / 3.0).sqrt() / 0.75;
        assert!((e.dv_rms_deg.unwrap() - rms).abs() < 1e-12);
        assert!((e.spin_rate_final.unwrap() - 1e-3).abs() < 1e-15);
        assert!((e.angmom_drift.unwrap() - 4e-6).abs() < 1e-18);
        // a second companion that happens to agree with the run (a half
        // step that shares its error) adds nothing: the other one counts
        let coinciding = run.clone();
        let e = ErrorEstimate::of(
            &run,
            &[(coinciding.clone(), 0.5), (companion.clone(), 0.25)],
        );
        assert!((e.spin_rate_final.unwrap() - 1e-3).abs() < 1e-15);
        assert!((e.dv_rms_deg.unwrap() - rms).abs() < 1e-12);
        let e = ErrorEstimate::of(&run, &[(companion, 0.25), (coinciding, 0.5)]);
        assert!((e.angmom_drift.unwrap() - 4e-6).abs() < 1e-18);
    }

    #[test]
    fn a_miss_is_redone_within_the_cost_cap_and_probed_past_it() {
        // 12x the tolerance: to half of it at slope 0.8 is 24^1.25 = 53x
        // tighter, within sdirk2's cap of 8^2 = 64
        let RedoPlan::Redo(tolerance) = redo_plan(1e-4, 1.2e-3, 2) else {
            panic!("a redo")
        };
        assert!((1e-4 / tolerance / 24f64.powf(1.25) - 1.0).abs() < 1e-12);
        // 30x: 60^1.25 = 167x, past sdirk2's cap but not sdirk3's (512)
        assert!(
            matches!(redo_plan(1e-4, 3e-3, 2), RedoPlan::Probe(tolerance) if tolerance == 1e-4 / PROBE_RATIO)
        );
        assert!(matches!(redo_plan(1e-4, 3e-3, 3), RedoPlan::Redo(_)));
        assert_eq!(redo_plan(TOLERANCE_FLOOR, 1.0, 2), RedoPlan::AtFloor);
        // never under the floor
        let RedoPlan::Redo(tolerance) = redo_plan(2e-10, 1e-8, 3) else {
            panic!("a redo")
        };
        assert_eq!(tolerance, TOLERANCE_FLOOR);
    }

    #[test]
    fn the_verdict_follows_the_slope_and_the_level_of_the_redo() {
        let verdict = |first: Real, then: Real| {
            Accuracy::missed(
                1e-4,
                first,
                Redo::Redone {
                    tolerance: 1e-6,
                    estimate: Some(then),
                },
                None,
            )
        };
        // 100x tighter: slope 1 brings 2e-3 to 2e-5, slope 0.2 to 8e-4
        assert_eq!(verdict(2e-3, 2e-5).status, Status::Completed);
        assert_eq!(verdict(2e-3, 2e-5).tolerance_run, Some(1e-6));
        assert_eq!(verdict(2e-3, 8e-4).status, Status::Unresolved);
        // converging (slope 0.5) but still over 10x: inaccurate
        assert_eq!(verdict(1e-1, 1e-2).status, Status::Inaccurate);
        // under 10x (7.6x) yet at a slope of 0.1: the estimate is not to be trusted
        assert_eq!(
            verdict(1.2e-3, 1.2e-3 / 100f64.powf(0.1)).status,
            Status::Unresolved
        );
        let probed = |slope: Real| {
            Accuracy::missed(
                1e-4,
                1.0,
                Redo::Probed {
                    tolerance: 2.5e-5,
                    needed: 1e-9,
                    slope,
                },
                None,
            )
            .status
        };
        assert_eq!(probed(0.1), Status::Unresolved);
        assert_eq!(probed(0.9), Status::Inaccurate);
        let off = Accuracy::missed(1e-4, 2e-3, Redo::Off, None);
        assert_eq!(off.status, Status::Inaccurate);
        assert!(off.note.unwrap().contains("20x integrator.tolerance"));
    }

    #[test]
    fn the_spread_is_the_range_of_each_result() {
        let q = |t_end: Real, dv: Real, w: Option<Real>| Quantities {
            t_end,
            dv_mean_deg: Some(dv),
            spin_rate_final: w,
        };
        let spread = Quantities::spread(&[
            q(10.0, 12.0, Some(1.0)),
            q(10.5, 11.0, Some(1.25)),
            q(9.75, 12.5, Some(1.0)),
        ]);
        assert_eq!(spread.t_end, 0.75);
        assert_eq!(spread.dv_mean_deg, Some(1.5));
        assert_eq!(spread.spin_rate_final, Some(0.25));
        // a result one integration lacks has no spread
        let spread = Quantities::spread(&[q(1.0, 1.0, None), q(1.0, 2.0, Some(1.0))]);
        assert_eq!(spread.spin_rate_final, None);
    }
}
