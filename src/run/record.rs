//! A run's record: a sample as a row, what the summary needs of the samples,
//! and the summary. Format-agnostic: `output` decides how rows and summaries
//! are written.

use crate::integrate::MethodKind;
use crate::math::Real;
use crate::model::Model;
use crate::model::energy::EnergyAccount;
use crate::model::metrics::angle_stats;
use crate::run::estimate::{Accuracy, EstimateReport};
use crate::run::{Observer, ObserverError, Outcome, RunEnd, Sample, Status};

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
    /// The energy `E` [J] (`run.energy_account`).
    pub energy: Option<Real>,
    /// `E − E(0) − W − Σ jumps` [J] (`run.energy_account`).
    pub energy_drift: Option<Real>,
    /// Tip position [m].
    pub tip: [Real; 3],
    /// Boundary-link tension [N].
    pub boundary_tension: Real,
    /// Largest distance of a descended node from `y = 0, z = r` [m].
    pub max_offline: Real,
}

impl Row {
    /// The row of a sample.
    pub fn of(s: &Sample<'_>) -> Row {
        let d = s.diagnostics;
        let tip = s.state.pos.get(0);
        let spin = d.spin;
        Row {
            t: s.t,
            step: s.step,
            phi: s.phi,
            deployed_length: d.deployed_length,
            descended: s.descended,
            spin_rate: spin.map(|x| x.spin_rate),
            spin_rate_eq18: spin.map(|x| x.spin_rate_eq18),
            spin_angle: spin.map(|x| x.spin_angle),
            torque: spin.map(|x| x.torque),
            dv_deg: d.delta_upsilon.map(Real::to_degrees),
            lag_deg: d.lag.map(Real::to_degrees),
            angmom: spin.map(|x| x.angular_momentum.current),
            angmom_drift: spin.map(|x| x.angular_momentum.relative_drift()),
            energy: d.energy.map(|e| e.current()),
            energy_drift: d.energy.map(|e| e.drift()),
            tip: [tip.x, tip.y, tip.z],
            boundary_tension: d.boundary_tension,
            max_offline: d.max_offline,
        }
    }
}

/// The paper's quasi-static criterion of a run of `model` with `record`
/// and `outcome`, with a spacecraft: `2·J_KA·v/(L0·H(0))` at the run's
/// largest pay-out speed `v`, `sin Δυ` of a straight blade trailing at the
/// angle the spin-down needs; over 1 there is no such angle and the blade
/// whips.
pub fn whip_index(model: &Model, record: &RunRecord, outcome: &Outcome) -> Option<Real> {
    let sc = model.spacecraft.as_ref()?;
    let h = outcome.angular_momentum?;
    Some(2.0 * sc.inertia * record.payout_speed_max / (sc.hub_offset * h.initial))
}

/// What a run's summary needs of its samples: the observer every run has.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunRecord {
    /// `(t [s], Δυ [deg])` at every sample where the chosen node has left.
    pub dv_deg: Vec<(Real, Real)>,
    /// The last sample's time [s] and step count.
    pub last: Option<(Real, u64)>,
    /// `Ω` and `Ω_18` [rad/s] at the last sample, with a spacecraft.
    pub last_spin: Option<(Real, Real)>,
    /// Largest `|H − H(0) − Σ jumps|/|H(0)|` over the samples, with a spacecraft.
    pub angmom_drift_max: Option<Real>,
    /// `(t [s], (H − H(0) − Σ jumps)/|H(0)|)` at every sample, with a spacecraft.
    pub angmom_drift: Vec<(Real, Real)>,
    /// Largest distance of a descended node from `y = 0, z = r` over the samples [m].
    pub max_offline_max: Real,
    /// Largest `|E − E(0) − W − Σ jumps|` [J] and largest size of the
    /// account [J] over the samples (`run.energy_account`).
    pub energy_drift: Option<(Real, Real)>,
    /// The energy account at the last sample (`run.energy_account`).
    pub last_energy: Option<EnergyAccount>,
    /// The last sample's time [s] and deployed length [m].
    pub last_deployed: Option<(Real, Real)>,
    /// The largest pay-out speed over a sample interval [m/s]: the deployed
    /// length's increase over the time between two samples.
    pub payout_speed_max: Real,
    /// The pay-out speed over the last sample interval [m/s].
    pub payout_speed_last: Option<Real>,
    /// What the samples less their estimated global error gave, where the
    /// run carries it ([`Sample::error_free`]).
    pub error_free: Option<ErrorFreeRecord>,
}

/// What a run's samples less their carried global error gave.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ErrorFreeRecord {
    /// `(t [s], Δυ [deg])` at every sample where the chosen node has left.
    pub dv_deg: Vec<(Real, Real)>,
    /// `Ω` [rad/s] at the last sample, with a spacecraft.
    pub last_spin_rate: Option<Real>,
}

impl Observer for RunRecord {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        if let Some(free) = s.error_free {
            let record = self.error_free.get_or_insert_default();
            if let Some(angle) = free.delta_upsilon {
                record.dv_deg.push((s.t, angle.to_degrees()));
            }
            record.last_spin_rate = free.spin_rate;
        }
        let d = s.diagnostics;
        if let Some(angle) = d.delta_upsilon {
            self.dv_deg.push((s.t, angle.to_degrees()));
        }
        self.last = Some((s.t, s.step));
        self.last_spin = d.spin.map(|x| (x.spin_rate, x.spin_rate_eq18));
        if let Some(spin) = d.spin {
            let drift = spin.angular_momentum.relative_drift();
            self.angmom_drift.push((s.t, drift));
            let size = drift.abs();
            self.angmom_drift_max = Some(self.angmom_drift_max.map_or(size, |m| m.max(size)));
        }
        self.max_offline_max = self.max_offline_max.max(d.max_offline);
        if let Some((t, length)) = self.last_deployed
            && s.t > t
        {
            let speed = (d.deployed_length - length) / (s.t - t);
            self.payout_speed_max = self.payout_speed_max.max(speed);
            self.payout_speed_last = Some(speed);
        }
        self.last_deployed = Some((s.t, d.deployed_length));
        if let Some(account) = d.energy {
            let (drift, size) = self.energy_drift.unwrap_or_default();
            self.energy_drift = Some((drift.max(account.drift().abs()), size.max(account.size())));
        }
        self.last_energy = d.energy;
        Ok(())
    }
}

impl RunRecord {
    /// The first result of a run with this record and `outcome` that is not
    /// finite, by the summary column it gives, and its value: a completed
    /// run must not report an infinity or a NaN (a spin rate or an angular
    /// momentum past f64's range, say, while the state itself stays finite).
    pub fn non_finite_result(&self, outcome: &Outcome) -> Option<(&'static str, Real)> {
        fn series<'a>(
            name: &'static str,
            values: &'a [(Real, Real)],
        ) -> impl Iterator<Item = (&'static str, Real)> + 'a {
            values.iter().map(move |&(_, v)| (name, v))
        }
        let spin = self.last_spin.into_iter();
        let energy = self.last_energy.into_iter();
        spin.clone()
            .map(|(w, _)| ("spin_rate_final", w))
            .chain(spin.map(|(_, w18)| ("spin_rate_final_eq18", w18)))
            .chain(series("angmom_drift_max", &self.angmom_drift))
            .chain(
                outcome
                    .angular_momentum
                    .map(|am| ("angmom_event_jumps", am.relative_event_jumps())),
            )
            .chain(series("dv_mean_deg", &self.dv_deg))
            .chain(std::iter::once(("max_offline_max", self.max_offline_max)))
            .chain(self.energy_drift.into_iter().flat_map(|(drift, size)| {
                [("energy_drift_max", drift), ("energy_drift_max", size)]
            }))
            .chain(energy.flat_map(|e| {
                [
                    ("drive_work", e.work.drive),
                    ("damping_work", e.work.damping),
                    ("forces_work", e.work.forces),
                    ("energy_event_jumps", e.event_jumps),
                ]
            }))
            .find(|(_, value)| !value.is_finite())
    }
}

/// How a run's `Δυ` is summarised (MODEL.md §9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsSettings {
    /// Node whose `Δυ` is reported, 1-based.
    pub node: usize,
    /// Window `W` of the moving average of `Δυ` [s].
    pub amplitude_window: Real,
    /// Initial time left out of the `Δυ` statistics [s].
    pub transient: Real,
}

/// The results of one run (the result columns of `summary.parquet`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    pub status: Status,
    pub message: String,
    /// The method that integrated the run (`integrator.method = "auto"`:
    /// the one it ran).
    pub method_run: MethodKind,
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
    /// Implicit steps halved after their iteration failed (fixed steps).
    pub halvings: u64,
    /// Steps the adaptive control rejected (error over the local tolerance, or a
    /// failed Newton iteration) and took again shorter.
    pub rejected_steps: u64,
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
    /// Largest `|E − E(0) − W − Σ jumps|` over the samples, over the
    /// account's largest size (`run.energy_account`).
    pub energy_drift_max: Option<Real>,
    /// Work of the drive or the reel's torque to the end [J].
    pub drive_work: Option<Real>,
    /// Work of the links' damping to the end [J].
    pub damping_work: Option<Real>,
    /// Work of the forces without a potential to the end [J].
    pub forces_work: Option<Real>,
    /// Sum of the energy's jumps at descents [J].
    pub energy_event_jumps: Option<Real>,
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
    /// The estimated RMS error of `Δυ(t)` over the run [deg] (`run.error_estimate`).
    pub dv_err_est_deg: Option<Real>,
    /// The estimated error of `Ω` at the end [rad/s] (`run.error_estimate`).
    pub spin_rate_final_err_est: Option<Real>,
    /// The estimated largest error of the relative angular-momentum drift
    /// over the samples (`run.error_estimate`).
    pub angmom_drift_err_est: Option<Real>,
    /// Wall time of the error estimate's run [s] (`run.error_estimate`).
    pub error_estimate_wall_s: Option<Real>,
    /// The tolerance the reported integration held [rad]: `integrator.tolerance`,
    /// or a redo's (`run.redo`; adaptive steps).
    pub tolerance_run: Option<Real>,
    /// The spread (largest less smallest) of `t_end` [s] over the run's
    /// integrations: the run, its error estimate's, a redo's
    /// (`run.error_estimate`).
    pub t_end_spread: Option<Real>,
    /// The spread of `dv_mean_deg` [deg] over those integrations.
    pub dv_mean_spread_deg: Option<Real>,
    /// The spread of `spin_rate_final` [rad/s] over those integrations.
    pub spin_rate_final_spread: Option<Real>,
    /// The largest pay-out speed over a sample interval [m/s]: the
    /// deployed length's increase over the time between two samples.
    pub payout_speed_max: Option<Real>,
    /// The pay-out speed over the last sample interval [m/s].
    pub payout_speed_final: Option<Real>,
    /// The paper's quasi-static criterion `2·J_KA·v/(L0·H(0))` at the largest
    /// pay-out speed `v` of the run: `sin Δυ` of a blade held straight by its
    /// spin; over 1 no such angle exists and the blade whips.
    pub whip_index: Option<Real>,
    /// Wall time of the run [s].
    pub wall_s: Real,
    /// Wall time per node and step [ns].
    pub ns_per_node_step: Real,
}

impl Summary {
    /// The summary of a run of `nodes` nodes from its record, its outcome and
    /// how it ended (`end`: the status after its outputs were closed), with
    /// its error estimate if one was asked for. A run that did not complete
    /// reports no physics metrics (they would describe a partial or broken
    /// run); an estimate whose run did not complete says why in the message.
    pub fn of(
        model: &Model,
        metrics: &MetricsSettings,
        method_run: MethodKind,
        record: &RunRecord,
        outcome: &Outcome,
        end: &RunEnd,
        (estimate, accuracy): (Option<&EstimateReport>, &Accuracy),
    ) -> Summary {
        let wall_s = outcome.wall.as_secs_f64();
        let node_steps = outcome.integrator_steps as Real * model.nodes() as Real;
        let mut summary = Summary {
            status: end.status,
            message: end.message.clone(),
            method_run,
            t_end: outcome.t_end,
            steps: outcome.steps,
            integrator_steps: outcome.integrator_steps,
            newton_iterations_mean: outcome.newton.and_then(|n| n.mean_iterations()),
            newton_iterations_max: outcome.newton.map(|n| n.max_iterations),
            newton_refactorisations: outcome.newton.map(|n| n.refactorisations),
            halvings: outcome.halvings,
            rejected_steps: outcome.rejected_steps,
            descents: outcome.descents,
            spin_rate_final: None,
            spin_rate_final_eq18: None,
            spin_rate_rel_err: None,
            angmom_drift_max: None,
            angmom_event_jumps: None,
            energy_drift_max: None,
            drive_work: None,
            damping_work: None,
            forces_work: None,
            energy_event_jumps: None,
            dv_final_deg: None,
            dv_mean_deg: None,
            dv_max_deg: None,
            dv_amp_max_deg: None,
            dv_amp_rel: None,
            max_offline_max: record.max_offline_max,
            dv_err_est_deg: None,
            spin_rate_final_err_est: None,
            angmom_drift_err_est: None,
            error_estimate_wall_s: (estimate.filter(|e| !e.runs.is_empty()))
                .map(|e| e.wall().as_secs_f64()),
            tolerance_run: accuracy.tolerance_run,
            t_end_spread: None,
            dv_mean_spread_deg: None,
            spin_rate_final_spread: None,
            payout_speed_max: None,
            payout_speed_final: None,
            whip_index: None,
            wall_s,
            ns_per_node_step: if node_steps > 0.0 {
                wall_s * 1e9 / node_steps
            } else {
                0.0
            },
        };
        // (a run interrupted in its error estimate's run is not done either)
        if outcome.termination.status() != Status::Completed || end.status == Status::Interrupted {
            return summary;
        }
        if let Some(spread) = accuracy.spread {
            summary.t_end_spread = Some(spread.t_end);
            summary.dv_mean_spread_deg = spread.dv_mean_deg;
            summary.spin_rate_final_spread = spread.spin_rate_final;
        }
        summary.payout_speed_max = Some(record.payout_speed_max);
        summary.payout_speed_final = record.payout_speed_last;
        summary.whip_index = whip_index(model, record, outcome);
        summary.spin_rate_final = record.last_spin.map(|(w, _)| w);
        summary.spin_rate_final_eq18 = record.last_spin.map(|(_, w18)| w18);
        summary.spin_rate_rel_err = match (summary.spin_rate_final, summary.spin_rate_final_eq18) {
            (Some(w), Some(w18)) if w18 != 0.0 => Some(((w - w18) / w18).abs()),
            _ => None,
        };
        summary.angmom_drift_max = record.angmom_drift_max;
        summary.angmom_event_jumps = outcome.angular_momentum.map(|am| am.relative_event_jumps());
        summary.energy_drift_max = record
            .energy_drift
            .map(|(drift, size)| if size > 0.0 { drift / size } else { drift });
        if let Some(e) = record.last_energy {
            summary.drive_work = Some(e.work.drive);
            summary.damping_work = Some(e.work.damping);
            summary.forces_work = Some(e.work.forces);
            summary.energy_event_jumps = Some(e.event_jumps);
        }
        let stats = angle_stats(&record.dv_deg, metrics.amplitude_window, metrics.transient);
        summary.dv_final_deg = stats.last;
        summary.dv_mean_deg = stats.mean;
        summary.dv_max_deg = stats.max;
        summary.dv_amp_max_deg = stats.amplitude_max;
        summary.dv_amp_rel = stats.amplitude_rel;
        if let Some(report) = estimate {
            let e = report.estimate.unwrap_or_default();
            summary.dv_err_est_deg = e.dv_rms_deg;
            summary.spin_rate_final_err_est = e.spin_rate_final;
            summary.angmom_drift_err_est = e.angmom_drift;
            if let Some(problem) = report.problem() {
                summary.message = format!("{}; {problem}", summary.message);
            }
        }
        summary
    }
}
