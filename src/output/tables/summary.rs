//! `summary.parquet`: one row per run, its resolved parameters and its results.

use super::columns::{Cell, Column, Kind, f, float, int, opt, status_column};
use crate::run::record::Summary;
use crate::scenario::keys::{Key, ValueKind};
use crate::scenario::{Scenario, StepChoice};

/// A run in `summary.parquet`: its id, its resolved scenario and its results.
#[derive(Debug, Clone)]
pub struct SummaryRecord {
    pub run_id: String,
    pub scenario: Scenario,
    pub summary: Summary,
}

/// The summary column of a scenario key: named by [`Key::column_name`], its
/// meaning and unit from the key's definition, its value the resolved one
/// (null where the key does not apply: a table that is not there, an option
/// the run does not use).
fn parameter_column(key: &'static Key) -> Column<SummaryRecord> {
    let kind = match key.kind {
        ValueKind::Number { .. } | ValueKind::SecondsOrAuto => Kind::Float64,
        ValueKind::Integer { .. } => Kind::Int64,
        ValueKind::Choice(_) | ValueKind::ChoiceOrBoolean(_) | ValueKind::Text => Kind::Utf8,
        ValueKind::Boolean => Kind::Boolean,
        ValueKind::Vector | ValueKind::Pairs => {
            unreachable!("{}: a list is not a summary column", key.path)
        }
    };
    let doc = format!("{}: {}", key.path, key.doc);
    Column::new(
        key.column_name(),
        kind,
        key.unit,
        doc,
        move |r: &SummaryRecord| {
            let value = r.scenario.value_of(key);
            match kind {
                Kind::Float64 => Cell::F64(value.and_then(|v| match v {
                    toml::Value::Float(x) => Some(x),
                    toml::Value::Integer(i) => Some(i as f64),
                    _ => None,
                })),
                Kind::Int64 => Cell::I64(value.and_then(|v| v.as_integer())),
                Kind::Utf8 | Kind::Dictionary => {
                    Cell::Text(value.and_then(|v| v.as_str().map(String::from)))
                }
                Kind::Boolean => Cell::Flag(value.and_then(|v| v.as_bool())),
            }
        },
    )
    .nullable()
}

/// The `method_run` columns' meaning.
pub(crate) const METHOD_RUN: &str = "the method that integrated the run: integrator.method, or for \"auto\" the one it ran (the message says why)";

/// The columns of `summary.parquet`.
pub fn summary_columns() -> Vec<Column<SummaryRecord>> {
    type R = SummaryRecord;
    let mut columns = vec![
        Column::new(
            "run_id",
            Kind::Utf8,
            "-",
            "stable hash of the resolved parameters and the model version",
            |r: &R| Cell::Str(r.run_id.to_string()),
        ),
        Column::new("scenario", Kind::Utf8, "-", "scenario name", |r: &R| {
            Cell::Str(r.scenario.name.clone())
        }),
        status_column(|r: &R| r.summary.status),
        Column::new(
            "message",
            Kind::Utf8,
            "-",
            "how the run ended (time and node for a divergence)",
            |r: &R| Cell::Str(r.summary.message.clone()),
        ),
    ];
    // the resolved parameters: every key with a column, in key order
    columns.extend(
        crate::scenario::all_keys()
            .filter(|k| k.summary)
            .map(parameter_column),
    );
    // parameters derived from them
    columns.extend([
        float(
            "rate",
            "rad/s",
            "the largest bobbin rate of the law (bobbin.rate for a constant law)",
            |r: &R| f(r.scenario.model.bobbin.law.max_rate()),
        ),
        float(
            "pitch",
            "m",
            "bobbin.pitch: radial growth of the winding per turn (0: one radius)",
            |r: &R| f(r.scenario.model.bobbin.pitch),
        ),
        float(
            "outer_radius",
            "m",
            "radius of the outermost turn, where the unwinding starts (bobbin.radius at pitch 0)",
            |r: &R| f(r.scenario.model.winding.outer_radius),
        ),
        Column::new(
            "forces",
            Kind::Utf8,
            "-",
            "the [[forces]] kinds, comma-separated (\"\" for none)",
            |r: &R| Cell::Str(r.scenario.force_kinds()),
        ),
        Column::new(
            "constants",
            Kind::Utf8,
            "-",
            "the [constants] as name=value, comma-separated in name order (\"\" for none): a swept constant tells the runs apart here",
            |r: &R| Cell::Str(r.scenario.constants_text()),
        ),
        Column::new(
            "step_auto",
            Kind::Boolean,
            "-",
            "whether the step was picked by step = \"auto\"",
            |r: &R| Cell::Bool(r.scenario.step_choice == StepChoice::Auto),
        ),
        Column::new(
            "error_estimate",
            Kind::Utf8,
            "-",
            "run.error_estimate: how the run's error was estimated: \"carried\" beside the run, against \"companions\", the run integrated at tighter settings, or \"when_whipping\": none unless its whip_index is over 1, then against companions (null: none)",
            |r: &R| {
                Cell::Text(r.scenario.error_estimate.as_ref().map(|m| m.name().to_string()))
            },
        )
        .nullable(),
        float(
            "step_bound",
            "s",
            "largest stable RK4 step of the linearised chain",
            |r: &R| f(r.scenario.bounds.rk4_step),
        ),
        float(
            "l0",
            "m",
            "nominal link length L/(n-1) (derived)",
            |r: &R| f(r.scenario.model.l0),
        ),
        float(
            "delta_phi",
            "rad",
            "node spacing on the bobbin L/(r(n-1)) (derived)",
            |r: &R| f(r.scenario.model.delta_phi),
        ),
    ]);
    columns.extend([
        // results
        Column::new(
            "method_run",
            Kind::Utf8,
            "-",
            METHOD_RUN,
            |r: &R| Cell::Str(r.summary.method_run.name().into()),
        ),
        float("t_end", "s", "time reached", |r: &R| f(r.summary.t_end)),
        Column::new(
            "steps",
            Kind::Int64,
            "-",
            "steps of integrator.step taken",
            |r: &R| int(r.summary.steps),
        ),
        Column::new(
            "integrator_steps",
            Kind::Int64,
            "-",
            "integrator steps: steps plus the splits at exact descent times and the halves of failed implicit steps",
            |r: &R| int(r.summary.integrator_steps),
        ),
        float(
            "newton_iterations_mean",
            "-",
            "sdirk2, sdirk3: mean Newton iterations per stage (null for rk4)",
            |r: &R| opt(r.summary.newton_iterations_mean),
        ),
        Column::new(
            "newton_iterations_max",
            Kind::Int64,
            "-",
            "sdirk2, sdirk3: most Newton iterations of one stage (null for rk4)",
            |r: &R| Cell::I64(r.summary.newton_iterations_max.map(i64::from)),
        ),
        Column::new(
            "newton_refactorisations",
            Kind::Int64,
            "-",
            "sdirk2, sdirk3: matrix factorisations beyond one per step, for slow contraction (null for rk4)",
            |r: &R| Cell::I64(r.summary.newton_refactorisations.map(|n| n as i64)),
        ),
        Column::new(
            "halvings",
            Kind::Int64,
            "-",
            "sdirk2, sdirk3 at a fixed step: steps retried as two halves after their Newton iteration failed",
            |r: &R| int(r.summary.halvings),
        ),
        Column::new(
            "rejected_steps",
            Kind::Int64,
            "-",
            "sdirk2, sdirk3 at adaptive steps: steps rejected (local error over its share of integrator.tolerance, a hundredth, or a failed Newton iteration) and taken again shorter",
            |r: &R| int(r.summary.rejected_steps),
        ),
        Column::new(
            "descents",
            Kind::Int64,
            "-",
            "nodes that left the bobbin during the run",
            |r: &R| int(r.summary.descents as u64),
        ),
        float(
            "spin_rate_final",
            "rad/s",
            "spin rate Omega at the end",
            |r: &R| opt(r.summary.spin_rate_final),
        ),
        float(
            "spin_rate_final_eq18",
            "rad/s",
            "Omega_18 of MODEL.md (18) at the end's deployed length",
            |r: &R| opt(r.summary.spin_rate_final_eq18),
        ),
        float(
            "spin_rate_rel_err",
            "1",
            "|Omega - Omega_18| / Omega_18 at the end",
            |r: &R| opt(r.summary.spin_rate_rel_err),
        ),
        float(
            "angmom_drift_max",
            "1",
            "max over samples of |H - H(0) - sum of event jumps| / |H(0)| (absolute, kg*m^2/s, if H(0) = 0)",
            |r: &R| opt(r.summary.angmom_drift_max),
        ),
        float(
            "angmom_event_jumps",
            "1",
            "sum of the angular-momentum jumps at descent events / |H(0)|",
            |r: &R| opt(r.summary.angmom_event_jumps),
        ),
        float(
            "energy_drift_max",
            "1",
            "run.energy_account: largest |E - E(0) - W - jumps| over the samples, over the account's largest size, the sum of its terms' magnitudes (the energy by kind: kinetic, elastic, potential, each |E_k(0)| + |E_k - E_k(0)|; |W_drive|, |W_damping|, |W_forces|, |jumps|): the integration error (and a method's numerical dissipation); E the inertial kinetic + elastic + gravity's potential (fixed frame) + a dynamic reel's energy (null when off)",
            |r: &R| opt(r.summary.energy_drift_max),
        ),
        float(
            "drive_work",
            "J",
            "run.energy_account: work put in by the bobbin's drive through the boundary link (prescribed law: -Q*phi_dot integrated) or by a dynamic reel's torque (tau*phi_dot), all blades, to the end",
            |r: &R| opt(r.summary.drive_work),
        ),
        float(
            "damping_work",
            "J",
            "run.energy_account: work of the links' damping (-d*zeta^2 integrated, <= 0), all blades, to the end",
            |r: &R| opt(r.summary.damping_work),
        ),
        float(
            "forces_work",
            "J",
            "run.energy_account: work of the forces without a potential (drag, sunlight, expressions, uniform loads, gravity on a spinning body) at the nodes' inertial velocities, all blades, to the end",
            |r: &R| opt(r.summary.forces_work),
        ),
        float(
            "energy_event_jumps",
            "J",
            "run.energy_account: sum of the energy's jumps at descent events (the node joining, the velocity turn, the links regrouped)",
            |r: &R| opt(r.summary.energy_event_jumps),
        ),
        float(
            "dv_final_deg",
            "deg",
            "angle dv (19) of the chosen node at the end",
            |r: &R| opt(r.summary.dv_final_deg),
        ),
        float(
            "dv_mean_deg",
            "deg",
            "mean dv over the samples with t >= transient",
            |r: &R| opt(r.summary.dv_mean_deg),
        ),
        float(
            "dv_max_deg",
            "deg",
            "largest dv over the samples with t >= transient",
            |r: &R| opt(r.summary.dv_max_deg),
        ),
        float(
            "dv_amp_max_deg",
            "deg",
            "largest |dv - centred moving average over amplitude_window| with t >= transient, where the whole window fits in the run",
            |r: &R| opt(r.summary.dv_amp_max_deg),
        ),
        float(
            "dv_amp_rel",
            "1",
            "dv_amp_max_deg / the moving average at the same sample",
            |r: &R| opt(r.summary.dv_amp_rel),
        ),
        float(
            "max_offline_max",
            "m",
            "largest distance of a descended node from the line y = 0, z = r over the samples",
            |r: &R| f(r.summary.max_offline_max),
        ),
        float(
            "dv_err_est_deg",
            "deg",
            "run.error_estimate: estimated RMS over the samples of the error of dv(t): carried, the RMS difference from dv of the samples less their carried error; against companions, the RMS difference from the run at the tighter setting over 1 - the error ratio it is expected to bring (a fixed step: the larger of the estimates at a half and a quarter of the step, ratios 2^-order and 4^-order, order 1 with end-of-step descents; a tenth of the tolerance, with sdirk3 for sdirk2: 1/10) (null when off or when that run did not complete)",
            |r: &R| opt(r.summary.dv_err_est_deg),
        ),
        float(
            "spin_rate_final_err_est",
            "rad/s",
            "run.error_estimate: estimated error of spin_rate_final, from the same difference (carried: the carried error of the spin rate at the last sample) (null without a spacecraft)",
            |r: &R| opt(r.summary.spin_rate_final_err_est),
        ),
        float(
            "angmom_drift_err_est",
            "1",
            "run.error_estimate: estimated largest error over the samples of the relative angular-momentum drift (H - H(0) - jumps)/|H(0)|, from the same difference; to be read against angmom_drift_max (carried: angmom_drift_max itself, the drift being the run's error in H where no force moves H; null with [[forces]] or without a spacecraft)",
            |r: &R| opt(r.summary.angmom_drift_err_est),
        ),
        float(
            "tolerance_run",
            "rad",
            "adaptive steps: the tolerance the reported integration held: integrator.tolerance, or the tighter one a redo took (run.redo: the estimate was over 10x integrator.tolerance) (null for a fixed step)",
            |r: &R| opt(r.summary.tolerance_run),
        ),
        float(
            "t_end_spread",
            "s",
            "run.error_estimate: largest less smallest t_end over the run's integrations (the run, its companions', a redo's or a probe's and their companions'): the reproducibility of the deployment time (null when off or integrated once: a carried estimate that held)",
            |r: &R| opt(r.summary.t_end_spread),
        ),
        float(
            "dv_mean_spread_deg",
            "deg",
            "run.error_estimate: largest less smallest dv_mean_deg over those integrations",
            |r: &R| opt(r.summary.dv_mean_spread_deg),
        ),
        float(
            "spin_rate_final_spread",
            "rad/s",
            "run.error_estimate: largest less smallest spin_rate_final over those integrations (null without a spacecraft)",
            |r: &R| opt(r.summary.spin_rate_final_spread),
        ),
        float(
            "payout_speed_max",
            "m/s",
            "the largest pay-out speed over a sample interval: the deployed length's increase between two samples over their interval",
            |r: &R| opt(r.summary.payout_speed_max),
        ),
        float(
            "payout_speed_final",
            "m/s",
            "the pay-out speed over the last sample interval (null for a single sample)",
            |r: &R| opt(r.summary.payout_speed_final),
        ),
        float(
            "whip_index",
            "1",
            "the paper's quasi-static criterion 2*J_KA*v/(L0*H(0)) at the run's largest pay-out speed v over a sample interval: sin dv of a straight blade trailing at the angle the spin-down needs (J_KA*dOmega/dt = -L0*T*sin dv, T the blades' root tension, Omega = H(0)/J(l)); over 1 no such angle exists and the blade whips (null without a spacecraft)",
            |r: &R| opt(r.summary.whip_index),
        ),
        float("wall_s", "s", "wall time of the run", |r: &R| {
            f(r.summary.wall_s)
        }),
        float(
            "ns_per_node_step",
            "ns",
            "wall time per node per integrator step",
            |r: &R| f(r.summary.ns_per_node_step),
        ),
        float(
            "error_estimate_wall_s",
            "s",
            "run.error_estimate: wall time of the companions' runs at the tighter settings, beside wall_s (null when off or carried: a carried estimate's cost is in wall_s)",
            |r: &R| opt(r.summary.error_estimate_wall_s),
        ),
    ]);
    columns
}
