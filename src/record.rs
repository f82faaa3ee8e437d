//! A run's record: every sample as a row, and the summary computed from them.
//! Format-agnostic: `output` decides how rows and summaries are written.

use crate::math::Real;
use crate::metrics::angle_stats;
use crate::runner::{Observer, ObserverError, Outcome, Sample};
use crate::scenario::Scenario;

/// One sample of a run (the columns of `timeseries.parquet`).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Time [s].
    pub t: Real,
    /// Steps taken.
    pub step: u64,
    /// Bobbin angle `φ` [rad].
    pub phi: Real,
    /// Deployed length `r·φ` [m].
    pub deployed_length: Real,
    /// Descended nodes `D`.
    pub descended: usize,
    /// `Ω` [rad/s].
    pub spin_rate: Option<Real>,
    /// `Ω_18(r·φ)` [rad/s].
    pub spin_rate_eq18: Option<Real>,
    /// `ψ` [rad].
    pub spin_angle: Option<Real>,
    /// Torque on the body [N·m].
    pub torque: Option<Real>,
    /// `Δυ` of the chosen node [deg].
    pub dv_deg: Option<Real>,
    /// Signed lag of the chosen node [deg].
    pub lag_deg: Option<Real>,
    /// `H` [kg·m²/s].
    pub angmom: Option<Real>,
    /// `(H − H(0) − Σ jumps)/|H(0)|`.
    pub angmom_drift: Option<Real>,
    /// Tip position [m].
    pub tip: [Real; 3],
    /// Boundary-link tension [N].
    pub boundary_tension: Real,
    /// Largest distance of a descended node from `y = 0, z = r` [m].
    pub max_offline: Real,
}

/// The observer that keeps every sample as a [`Row`].
#[derive(Debug, Clone, Default)]
pub struct SampleLog {
    pub rows: Vec<Row>,
}

impl Observer for SampleLog {
    fn on_sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        let d = s.diagnostics;
        let tip = s.state.pos[0];
        let spin = d.spin;
        self.rows.push(Row {
            t: s.t,
            step: s.step,
            phi: s.phi,
            deployed_length: d.deployed_length,
            descended: s.descended,
            spin_rate: spin.map(|x| x.spin_rate),
            spin_rate_eq18: spin.map(|x| x.spin_rate_eq18),
            spin_angle: spin.map(|x| x.spin_angle),
            torque: spin.map(|x| x.torque),
            dv_deg: d.dv.map(Real::to_degrees),
            lag_deg: d.lag.map(Real::to_degrees),
            angmom: spin.map(|x| x.angular_momentum.current),
            angmom_drift: spin.map(|x| x.angular_momentum.relative_drift()),
            tip: [tip.x, tip.y, tip.z],
            boundary_tension: d.boundary_tension,
            max_offline: d.max_offline,
        });
        Ok(())
    }
}

/// The results of one run (the result columns of `summary.parquet`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Summary {
    pub status: String,
    pub message: String,
    /// Time reached [s].
    pub t_end: Real,
    pub steps: u64,
    /// Integrator steps: `steps` plus the splits at exact descent times.
    pub integrator_steps: u64,
    /// Mean Newton iterations per stage (implicit methods).
    pub newton_iterations_mean: Option<Real>,
    /// Most Newton iterations of one stage (implicit methods).
    pub newton_iterations_max: Option<u32>,
    /// Factorisations beyond one per step (implicit methods).
    pub newton_refactorisations: Option<u64>,
    /// Implicit steps halved after their iteration failed.
    pub halvings: u64,
    /// Nodes that left the bobbin.
    pub descents: usize,
    /// `Ω` at the end [rad/s].
    pub spin_rate_final: Option<Real>,
    /// `Ω_18` at the end [rad/s].
    pub spin_rate_final_eq18: Option<Real>,
    /// `|Ω − Ω_18|/Ω_18` at the end.
    pub spin_rate_rel_err: Option<Real>,
    /// Largest `|H − H(0) − Σ jumps|/|H(0)|` over the samples.
    pub angmom_drift_max: Option<Real>,
    /// `Σ jumps/|H(0)|` over the run.
    pub angmom_event_jumps: Option<Real>,
    /// `Δυ` at the end [deg].
    pub dv_final_deg: Option<Real>,
    /// Mean `Δυ` after the transient [deg].
    pub dv_mean_deg: Option<Real>,
    /// Largest `Δυ` after the transient [deg].
    pub dv_max_deg: Option<Real>,
    /// Largest oscillation amplitude `|Δυ − Δῡ|` after the transient [deg].
    pub dv_amp_max_deg: Option<Real>,
    /// That amplitude over `Δῡ` at the same time.
    pub dv_amp_rel: Option<Real>,
    /// Largest distance of a descended node from `y = 0, z = r` over the samples [m].
    pub max_offline_max: Real,
    /// Wall time of the run [s].
    pub wall_s: Real,
    /// Wall time per node and step [ns].
    pub ns_per_node_step: Real,
}

impl Summary {
    /// The summary of a run from its samples and outcome. A run that did not
    /// complete reports no physics metrics (they would describe a partial or
    /// broken run).
    pub fn of(scenario: &Scenario, log: &SampleLog, outcome: &Outcome) -> Summary {
        let termination = &outcome.termination;
        let wall_s = outcome.wall.as_secs_f64();
        let node_steps = outcome.integrator_steps as Real * scenario.model.nodes() as Real;
        let mut summary = Summary {
            status: termination.status().to_string(),
            message: termination.message(),
            t_end: outcome.t_end,
            steps: outcome.steps,
            integrator_steps: outcome.integrator_steps,
            newton_iterations_mean: outcome
                .newton
                .filter(|n| n.stages > 0)
                .map(|n| n.iterations as Real / n.stages as Real),
            newton_iterations_max: outcome.newton.map(|n| n.max_iterations),
            newton_refactorisations: outcome.newton.map(|n| n.refactorisations),
            halvings: outcome.halvings,
            descents: outcome.descents,
            max_offline_max: log.rows.iter().map(|r| r.max_offline).fold(0.0, Real::max),
            wall_s,
            ns_per_node_step: if node_steps > 0.0 {
                wall_s * 1e9 / node_steps
            } else {
                0.0
            },
            ..Summary::default()
        };
        if termination.status() != "completed" {
            return summary;
        }
        let last = log.rows.last();
        summary.spin_rate_final = last.and_then(|r| r.spin_rate);
        summary.spin_rate_final_eq18 = last.and_then(|r| r.spin_rate_eq18);
        summary.spin_rate_rel_err = match (summary.spin_rate_final, summary.spin_rate_final_eq18) {
            (Some(w), Some(w18)) if w18 != 0.0 => Some(((w - w18) / w18).abs()),
            _ => None,
        };
        summary.angmom_drift_max = log
            .rows
            .iter()
            .filter_map(|r| r.angmom_drift)
            .map(Real::abs)
            .reduce(Real::max);
        summary.angmom_event_jumps = outcome.angular_momentum.map(|am| am.relative_event_jumps());
        let angles: Vec<(Real, Real)> = log
            .rows
            .iter()
            .filter_map(|r| r.dv_deg.map(|a| (r.t, a)))
            .collect();
        let stats = angle_stats(&angles, scenario.amplitude_window, scenario.transient);
        summary.dv_final_deg = stats.last;
        summary.dv_mean_deg = stats.mean;
        summary.dv_max_deg = stats.max;
        summary.dv_amp_max_deg = stats.amplitude_max;
        summary.dv_amp_rel = stats.amplitude_rel;
        summary
    }
}
