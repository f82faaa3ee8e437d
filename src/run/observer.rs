//! The observer protocol: what a writer, a recorder or a progress display is
//! given of a run, and when. An observer is told the run starts, is given
//! every sample (`t = 0`, each sample time, the last state), and is told how
//! the run ended — completed, or why not — so that it can close what it
//! writes; one dropped without [`Observer::finish`] leaves nothing behind.

use crate::math::Real;
use crate::model::energy::EnergyAccount;
use crate::model::state::State;
use crate::run::Status;
use crate::run::ledger::AngularMomentum;

/// What observers are given at each sample.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    /// Time [s].
    pub t: Real,
    /// Steps taken so far.
    pub step: u64,
    /// Bobbin angle `φ` [rad].
    pub phi: Real,
    /// Number of descended nodes `D`.
    pub descended: usize,
    /// The whole state.
    pub state: &'a State,
    /// Derived quantities.
    pub diagnostics: &'a Diagnostics,
    /// The axial tension [N] of the link from free node `i` to node `i + 1`
    /// (0-based, node 0 the tip), for every free node (the nodes before the
    /// boundary node); positive in tension, 0 for a slack tension-only link.
    pub link_tensions: &'a [Real],
    /// What the state less its estimated global error gives, where the run
    /// carries that error ([`State::error`]).
    pub error_free: Option<ErrorFree>,
}

/// What a sample's state less its estimated global error gives: the
/// results the run's error is estimated in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorFree {
    /// `Δυ` of the chosen node [rad], `None` while it is on the bobbin.
    pub delta_upsilon: Option<Real>,
    /// `Ω` [rad/s], with a spacecraft.
    pub spin_rate: Option<Real>,
}

/// Quantities derived from a state at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// Deployed length `r·φ` [m] (on a spiral, the thread paid out `s(φ)`).
    pub deployed_length: Real,
    /// `Δυ` of the chosen node [rad], `None` while it is on the bobbin.
    pub delta_upsilon: Option<Real>,
    /// Signed lag of the chosen node [rad], `None` while it is on the bobbin.
    pub lag: Option<Real>,
    /// Axial tension of the boundary link [N].
    pub boundary_tension: Real,
    /// Largest distance of a descended node from `y = 0, z = r` [m] (on a
    /// spiral, `z` = its turn's radius).
    pub max_offline: Real,
    /// Spacecraft quantities, when there is one.
    pub spin: Option<SpinDiagnostics>,
    /// The energy account (`run.energy_account`).
    pub energy: Option<EnergyAccount>,
}

/// The spacecraft part of [`Diagnostics`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpinDiagnostics {
    /// `Ω` [rad/s].
    pub spin_rate: Real,
    /// `ψ` [rad].
    pub spin_angle: Real,
    /// `Ω_18(r·φ)` [rad/s].
    pub spin_rate_eq18: Real,
    /// Torque on the body `M` (15) [N·m].
    pub torque: Real,
    /// The angular-momentum account.
    pub angular_momentum: AngularMomentum,
}

/// How a run ended, as its observers are told.
#[derive(Debug, Clone, PartialEq)]
pub struct RunEnd {
    pub status: Status,
    /// How it ended, in words (time and node for a divergence).
    pub message: String,
}

/// An error an observer reports: during the run it ends the run with
/// [`crate::run::Termination::ObserverFailed`]; at the finish it makes the
/// run's status [`Status::Error`].
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// Something fed with a run's samples (a writer, a recorder, a progress bar).
pub trait Observer {
    /// Before the first sample (a writer opens its file here).
    fn start(&mut self) -> Result<(), ObserverError> {
        Ok(())
    }

    /// Called at `t = 0`, at every sample time, and at the last state.
    fn sample(&mut self, sample: &Sample<'_>) -> Result<(), ObserverError>;

    /// After the last sample, with how the run ended — also when it failed,
    /// so that a writer can close its file whole. Called at most once that
    /// matters: a second call does nothing.
    fn finish(&mut self, _end: &RunEnd) -> Result<(), ObserverError> {
        Ok(())
    }
}
