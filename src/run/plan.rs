//! What a run is planned to do: how its steps are chosen, when it is sampled
//! and when it ends. The runner asks the plan for a step control and a sample
//! clock and follows them; the cost estimates, the node-step limit and the
//! order of a sweep read [`RunPlan::expected_steps`].

use crate::integrate::{FixedSteps, StepControl};
use crate::math::Real;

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
    /// a step time.
    Fixed { step: Real, sample_every: u64 },
}

impl RunPlan {
    /// The step [s] the plan starts with (the fixed step).
    pub fn step(&self) -> Real {
        match self.steps {
            StepPlan::Fixed { step, .. } => step,
        }
    }

    /// The simulated time [s] between samples.
    pub fn sample_interval(&self) -> Real {
        match self.steps {
            StepPlan::Fixed { step, sample_every } => sample_every as Real * step,
        }
    }

    /// The steps a run from `t_start` [s] is expected to take (exact for a
    /// fixed step).
    pub fn expected_steps(&self, t_start: Real) -> u64 {
        match self.steps {
            StepPlan::Fixed { step, .. } => FixedSteps::new(t_start, step, self.end_time).total(),
        }
    }

    /// The step control of a run from `t_start` [s].
    pub fn step_control(&self, t_start: Real) -> impl StepControl + use<> {
        match self.steps {
            StepPlan::Fixed { step, .. } => FixedSteps::new(t_start, step, self.end_time),
        }
    }

    /// The sample times of a run from `t_start` [s].
    pub fn sample_clock(&self, t_start: Real) -> SampleClock {
        match self.steps {
            StepPlan::Fixed { step, sample_every } => SampleClock {
                grid: FixedSteps::new(t_start, step, self.end_time),
                every: sample_every,
            },
        }
    }
}

/// The times a run is sampled at, after its start: `t_start + k·Δ` for
/// `k = 1, 2, …`, and the end. With a fixed step `Δ` is a whole number of
/// steps and each time is computed as the step time it is, so that the
/// steps land on the samples exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleClock {
    grid: FixedSteps,
    every: u64,
}

impl SampleClock {
    /// The `k`-th sample time [s] after the start (the end once past it).
    pub fn time(&self, k: u64) -> Real {
        self.grid.time_of_step(k.saturating_mul(self.every))
    }
}
