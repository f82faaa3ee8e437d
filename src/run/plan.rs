//! What a run is planned to do: how its steps are chosen, when it is sampled
//! and when it ends. The runner asks the plan for a step control and a sample
//! clock and follows them; the cost estimates, the node-step limit and the
//! order of a sweep read [`RunPlan::expected_steps`].

use crate::integrate::{AdaptiveSteps, ErrorNorm, ErrorScales, FixedSteps, StepControl};
use crate::math::Real;
use crate::model::Model;

/// An adaptive run's first step turns the bobbin (or the body) by this angle [rad] at most.
pub const FIRST_STEP_TURN: Real = 0.05;

/// An adaptive run's first step pays out at most this fraction of `l0`.
pub const FIRST_STEP_PAYOUT: Real = 0.01;

/// How a run is stepped, sampled and ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunPlan {
    /// How the steps are chosen.
    pub steps: StepPlan,
    /// End time [s]: full deployment or the given end time, whichever is first.
    pub end_time: Real,
    /// Whether `end_time` is the full deployment (rather than a given end time).
    pub ends_fully_deployed: bool,
}

/// How the steps of a run are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepPlan {
    /// A fixed step `step` [s], with `sample_every` steps between samples:
    /// the sample interval is `sample_every·step`, and every sample time is
    /// a step time; unless `off_grid` holds the sample interval [s], when it
    /// is not a whole number of steps: the samples are then at its multiples
    /// and cut the steps they fall in.
    Fixed {
        step: Real,
        sample_every: u64,
        off_grid: Option<Real>,
    },
    /// Steps chosen by a local error estimate against `scales` (an
    /// embedded pair whose local error is `O(h^error_order)`), starting at
    /// `initial_step` [s], at most `max_step` [s]; samples every
    /// `sample_interval` [s], on its multiples, interpolated within the steps.
    Adaptive {
        scales: ErrorScales,
        error_order: u32,
        initial_step: Real,
        max_step: Real,
        sample_interval: Real,
    },
}

impl StepPlan {
    /// A fixed step `step` [s] sampled every `sample_interval` [s]: on step
    /// times when the interval is a whole number of steps, or when the step
    /// is longer than the interval (every step is then a sample: a step is
    /// not cut to sample more often than it is taken); else on the
    /// interval's multiples, cutting the steps they fall in.
    pub fn fixed(step: Real, sample_interval: Real) -> StepPlan {
        let sample_every = ((sample_interval / step).round() as u64).max(1);
        let on_grid = step >= sample_interval
            || (sample_every as Real * step - sample_interval).abs() <= 1e-9 * sample_interval;
        StepPlan::Fixed {
            step,
            sample_every,
            off_grid: (!on_grid).then_some(sample_interval),
        }
    }
}

impl StepPlan {
    /// Steps of a method whose local error is `O(h^error_order)`, held to
    /// `tolerance` in `norm` on `model`
    /// (the scales of [`ErrorScales::of`]), sampled every `sample_interval` [s],
    /// for a run to `end_time` [s]: the first step the smaller of
    /// [`FIRST_STEP_TURN`] of turn and [`FIRST_STEP_PAYOUT`]·`l0` paid out
    /// (5 ms on the paper's case), the longest a quarter turn of the bobbin
    /// or the body, whichever turns faster (a longer step could alias the
    /// rotation whatever its error estimate says), and at most the run.
    pub fn adaptive(
        model: &Model,
        error_order: u32,
        tolerance: Real,
        norm: ErrorNorm,
        sample_interval: Real,
        end_time: Real,
    ) -> StepPlan {
        let rate = model.bobbin.law.max_rate();
        let fastest_turn = rate.max(model.spacecraft.as_ref().map_or(0.0, |s| s.spin_rate.abs()));
        let mut first = sample_interval.min(end_time);
        let mut max_step = end_time;
        if fastest_turn > 0.0 {
            first = first.min(FIRST_STEP_TURN / fastest_turn);
            max_step = max_step.min(std::f64::consts::FRAC_PI_2 / fastest_turn);
        }
        let payout_speed = model.winding.outer_radius * rate;
        if payout_speed > 0.0 {
            first = first.min(FIRST_STEP_PAYOUT * model.l0 / payout_speed);
        }
        StepPlan::Adaptive {
            scales: ErrorScales::of(model, tolerance, norm),
            error_order,
            initial_step: first,
            max_step,
            sample_interval,
        }
    }
}

impl RunPlan {
    /// The step [s] the plan starts with (the fixed step).
    pub fn step(&self) -> Real {
        match self.steps {
            StepPlan::Fixed { step, .. } => step,
            StepPlan::Adaptive { initial_step, .. } => initial_step,
        }
    }

    /// Whether the samples are interpolated between step ends (an adaptive
    /// plan), rather than landed on by cutting the steps.
    pub fn interpolates_samples(&self) -> bool {
        matches!(self.steps, StepPlan::Adaptive { .. })
    }

    /// The error scales of an adaptive plan.
    pub fn error_scales(&self) -> Option<ErrorScales> {
        match self.steps {
            StepPlan::Fixed { .. } => None,
            StepPlan::Adaptive { scales, .. } => Some(scales),
        }
    }

    /// The simulated time [s] between samples.
    pub fn sample_interval(&self) -> Real {
        match self.steps {
            StepPlan::Fixed {
                step,
                sample_every,
                off_grid,
            } => off_grid.unwrap_or(sample_every as Real * step),
            StepPlan::Adaptive {
                sample_interval, ..
            } => sample_interval,
        }
    }

    /// The steps a run from `t_start` [s] is expected to take (exact for a
    /// fixed step; for an adaptive one, counted at its initial step, which
    /// is at most a sample interval: not what the run takes).
    pub fn expected_steps(&self, t_start: Real) -> u64 {
        match self.steps {
            StepPlan::Adaptive { initial_step, .. } => {
                FixedSteps::new(t_start, initial_step, self.end_time).total()
            }
            StepPlan::Fixed { step, off_grid, .. } => {
                let grid = FixedSteps::new(t_start, step, self.end_time).total();
                // a sample off the grid cuts a step in two
                grid + off_grid.map_or(0, |dt| ((self.end_time - t_start) / dt).floor() as u64)
            }
        }
    }

    /// The step control of a run from `t_start` [s].
    pub fn step_control(&self, t_start: Real) -> Box<dyn StepControl> {
        match self.steps {
            StepPlan::Fixed { step, .. } => Box::new(FixedSteps::new(t_start, step, self.end_time)),
            StepPlan::Adaptive {
                error_order,
                initial_step,
                max_step,
                ..
            } => Box::new(AdaptiveSteps::new(
                error_order,
                initial_step,
                max_step,
                self.end_time - t_start,
            )),
        }
    }

    /// The sample times of a run from `t_start` [s].
    pub fn sample_clock(&self, t_start: Real) -> SampleClock {
        match self.steps {
            StepPlan::Fixed {
                step,
                sample_every,
                off_grid,
            } => SampleClock {
                grid: FixedSteps::new(t_start, step, self.end_time),
                every: sample_every,
                off_grid,
            },
            StepPlan::Adaptive {
                sample_interval, ..
            } => SampleClock {
                grid: FixedSteps::new(t_start, sample_interval, self.end_time),
                every: 1,
                off_grid: None,
            },
        }
    }
}

/// The times a run is sampled at, after its start: `t_start + k·Δ` for
/// `k = 1, 2, …`, and the end. When `Δ` is a whole number of steps each time
/// is computed as the step time it is, so that the steps land on the samples
/// exactly; else (`off_grid` = `Δ`) the samples cut the steps they fall in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleClock {
    grid: FixedSteps,
    every: u64,
    off_grid: Option<Real>,
}

impl SampleClock {
    /// The `k`-th sample time [s] after the start (the end once past it).
    pub fn time(&self, k: u64) -> Real {
        match self.off_grid {
            None => self.grid.time_of_step(k.saturating_mul(self.every)),
            Some(interval) => self.grid.time_after(k as Real * interval),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_step_times_unless_the_interval_is_not_a_whole_number_of_steps() {
        let off_grid = |step, interval| match StepPlan::fixed(step, interval) {
            StepPlan::Fixed { off_grid, .. } => off_grid,
            StepPlan::Adaptive { .. } => unreachable!("a fixed plan"),
        };
        assert_eq!(off_grid(1e-3, 0.01), None);
        // 0.02 / 3.2e-4 = 62.5 steps: samples on 0.02's multiples
        assert_eq!(off_grid(3.2e-4, 0.02), Some(0.02));
        // longer than the interval: every step a sample, none cut
        assert_eq!(off_grid(0.03, 0.01), None);
        assert_eq!(off_grid(0.025, 0.01), None);
        let plan = RunPlan {
            steps: StepPlan::fixed(3.2e-4, 0.02),
            end_time: 0.05,
            ends_fully_deployed: false,
        };
        let clock = plan.sample_clock(0.0);
        // the second sample, 0.04 = 125 steps, is that step's time
        let times: Vec<Real> = (1..=3).map(|k| clock.time(k)).collect();
        assert_eq!(times, [0.02, 125.0 * 3.2e-4, 0.05]);
        assert_eq!(plan.sample_interval(), 0.02);
    }
}
