//! One simulation: the loop that steps the model, times the descent events
//! and the velocity turn, samples, and ends the run ([`simulation`]); what it
//! is planned to do ([`plan`]); the protocol of the observers it feeds
//! ([`observer`]); how it ended ([`Termination`], [`Status`]); and the record
//! a run keeps of itself and its summary ([`record`]).
//!
//! Observers (writers, progress, metric recorders) only see samples; they
//! never reach into the physics, and nothing here knows a file format.

pub mod clock;
pub mod estimate;
mod events;
mod ledger;
pub mod observer;
pub mod plan;
pub mod record;
mod sampler;
pub mod simulation;

pub use ledger::AngularMomentum;
pub use observer::{
    Diagnostics, ErrorFree, Observer, ObserverError, RunEnd, Sample, SpinDiagnostics,
};
pub use plan::{RunPlan, SampleClock, StepPlan};
pub use simulation::{MAX_HALVINGS, Simulation};

use std::time::Duration;

use crate::integrate::{NewtonStats, StepFailure};
use crate::math::Real;
use crate::names::named_enum;

named_enum! {
    /// How a run ended, in one word: the `status` of every output.
    pub enum Status {
        /// Ran to its end (full deployment or the end time): the results
        /// hold, at the accuracy asked where the run estimated its error
        /// (`run.error_estimate`, adaptive steps: within
        /// [`estimate::MISSED_FACTOR`] x `integrator.tolerance`).
        Completed = "completed",
        /// Ran to its end, but its error estimate stayed over
        /// [`estimate::MISSED_FACTOR`] x `integrator.tolerance` (after a redo
        /// at a tighter one, `run.redo`): the results are not as accurate as
        /// asked; the message and `dv_err_est_deg` say by how much.
        Inaccurate = "inaccurate",
        /// Ran to its end, but its error did not fall with the tolerance of a
        /// redo: the motion itself is not reproducible (a whipping or slack
        /// blade); only the spreads of its results (`*_spread` columns) are
        /// to be read.
        Unresolved = "unresolved",
        /// The state or a result went non-finite, or the implicit iteration
        /// failed.
        Diverged = "diverged",
        /// Stopped by a signal; a rerun runs it again.
        Interrupted = "interrupted",
        /// An output failed, or the simulator panicked.
        Error = "error",
    }
}

impl Status {
    /// Whether the run reached its end, so that its results exist
    /// (completed, inaccurate or unresolved).
    pub fn reached_end(self) -> bool {
        matches!(
            self,
            Status::Completed | Status::Inaccurate | Status::Unresolved
        )
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Termination {
    /// The thread is fully paid out, `φ ≥ (n − 1)·Δφ`.
    FullyDeployed,
    /// The given end time was reached first.
    EndTime,
    /// The state went non-finite after the step ending at `t` [s]; `node` is the
    /// first bad node (1-based), `None` for the body, a dynamic reel or the
    /// time itself.
    Diverged { t: Real, node: Option<usize> },
    /// The run reached its end with its state finite, but a result it
    /// reports is not: `column` (a summary column) is `value` (an
    /// infinity or NaN), past what f64 holds or undefined.
    NonFiniteResult { column: &'static str, value: Real },
    /// The method's step from `t` [s] failed (an implicit method's Newton
    /// iteration did not converge).
    SolverFailed { t: Real, failure: StepFailure },
    /// The error control shrank the step from `t` [s] to `step` [s], below
    /// what it goes on with: the tolerance cannot be met there.
    StepTooSmall { t: Real, step: Real },
    /// The stop flag was raised; the run ended at `t` [s].
    Interrupted { t: Real },
    /// An observer failed (e.g. a write error).
    ObserverFailed { t: Real, message: String },
    /// The run panicked (a defect of the simulator, isolated to this run).
    Panicked { message: String },
    /// The implicit method's Newton iterations passed `budget` in the step
    /// ending at `t` [s] (`integrator.method = "auto"`: RK4 takes less work).
    OverBudget {
        t: Real,
        iterations: u64,
        budget: u64,
    },
    /// A dynamic reel turned back past the boundary node's descent angle
    /// (`phi` < `descent_angle`, rad) in the step ending at `t` [s]: the
    /// model pays thread out, it does not wind it back on.
    Rewound {
        t: Real,
        phi: Real,
        descent_angle: Real,
    },
}

impl Termination {
    /// The status this termination gives the run.
    pub fn status(&self) -> Status {
        match self {
            Termination::FullyDeployed | Termination::EndTime => Status::Completed,
            Termination::Diverged { .. }
            | Termination::NonFiniteResult { .. }
            | Termination::SolverFailed { .. }
            | Termination::StepTooSmall { .. }
            | Termination::Rewound { .. } => Status::Diverged,
            Termination::Interrupted { .. } | Termination::OverBudget { .. } => Status::Interrupted,
            Termination::ObserverFailed { .. } | Termination::Panicked { .. } => Status::Error,
        }
    }

    /// A human-readable message.
    pub fn message(&self) -> String {
        match self {
            Termination::FullyDeployed => "fully deployed".into(),
            Termination::EndTime => "end time reached".into(),
            Termination::Diverged {
                t,
                node: Some(node),
            } => {
                format!("state of node {node} went non-finite in the step ending at t = {t:.9} s")
            }
            Termination::Diverged { t, node: None } => {
                format!(
                    "the body's spin (or a dynamic reel's state, or the time) went non-finite in the step ending at t = {t:.9} s"
                )
            }
            Termination::NonFiniteResult { column, value } => format!(
                "the run reached its end, but its {column} is {value}: past the range of f64 \
                 (1.8e308) or undefined, so the run's results are not reported; the \
                 scenario's magnitudes (inertia, lengths, rates) are out of what it computes in"
            ),
            Termination::SolverFailed {
                t,
                failure: StepFailure::Newton(failure),
            } => format!(
                "Newton iteration of stage {} did not converge in the step from t = {t:.9} s, \
                 halved {MAX_HALVINGS} times ({} iterations, last update {:e} m); use a smaller \
                 integrator.step or a larger integrator.newton_tolerance",
                failure.stage, failure.iterations, failure.last_update
            ),
            Termination::StepTooSmall { t, step } => format!(
                "the error control shrank the step to {step:e} s at t = {t:.9} s, below 1e-12 of \
                 the run: integrator.tolerance cannot be met there"
            ),
            Termination::Interrupted { t } => format!("interrupted at t = {t:.6} s"),
            Termination::OverBudget {
                t,
                iterations,
                budget,
            } => format!(
                "the implicit method's {iterations} Newton iterations passed its budget of {budget} at t = {t:.6} s"
            ),
            Termination::ObserverFailed { t, message } => {
                format!("output failed at t = {t:.6} s: {message}")
            }
            Termination::Panicked { message } => format!("internal error (panic): {message}"),
            Termination::Rewound {
                t,
                phi,
                descent_angle,
            } => format!(
                "the reel turned back to phi = {phi:.9} rad, before the boundary node's descent \
                 angle {descent_angle:.9} rad, in the step ending at t = {t:.9} s: the model pays \
                 thread out and does not wind it back on; bobbin.torque turns the reel backwards"
            ),
        }
    }
}

/// How a run ended and what it cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub termination: Termination,
    /// Time reached [s].
    pub t_end: Real,
    /// Steps taken (accepted).
    pub steps: u64,
    /// Steps the step control rejected and had taken again.
    pub rejected_steps: u64,
    /// Integrator steps taken: `steps` plus the splits at descent times and
    /// the halves of failed implicit steps.
    pub integrator_steps: u64,
    /// Implicit steps whose iteration failed and were halved.
    pub halvings: u64,
    /// The implicit integrator's Newton counts.
    pub newton: Option<NewtonStats>,
    /// Nodes that left the bobbin during the run.
    pub descents: usize,
    /// Wall time of the loop, observers included.
    pub wall: Duration,
    /// CPU time of the loop on its thread, observers included.
    pub cpu: Duration,
    /// The final angular-momentum account, with a spacecraft.
    pub angular_momentum: Option<AngularMomentum>,
}
