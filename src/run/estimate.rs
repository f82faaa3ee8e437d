//! A run's own global error, estimated (`run.error_estimate`): the run is
//! integrated again at tighter settings, its companions, and the difference
//! of what users read off the run and each companion is an estimate, scaled
//! by how much the companion is expected to cut the error (Richardson's
//! argument); the largest of them is the run's.

use crate::integrate::{DescentEvents, Method, MethodKind, NewtonSettings, Stepping};
use crate::math::Real;
use crate::model::metrics::compare_series;
use crate::run::Outcome;
use crate::run::plan::StepPlan;
use crate::run::record::RunRecord;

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
                    stepping.method = Method::Implicit {
                        kind,
                        newton: NewtonSettings {
                            tolerance: newton.tolerance.min(scales.local_tolerance / NEWTON_MARGIN),
                            ..newton
                        },
                    };
                }
                vec![Companion {
                    steps: StepPlan::Adaptive {
                        scales,
                        error_order,
                        initial_step,
                        max_step,
                        sample_interval,
                    },
                    stepping,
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

/// What the estimate came to: how its companions ran (up to the first that
/// did not complete) and, if they all completed, the estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateReport {
    /// The settings it was estimated against, and how each companion's run
    /// ended and what it cost.
    pub runs: Vec<(Companion, Outcome)>,
    /// The estimate, when every companion completed.
    pub estimate: Option<ErrorEstimate>,
}

impl EstimateReport {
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

    /// How the last companion run ended (the first that did not complete).
    pub fn last_termination(&self) -> Option<&crate::run::Termination> {
        self.runs.last().map(|(_, outcome)| &outcome.termination)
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
}
