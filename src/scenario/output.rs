//! `[output]`: what each run writes.

use super::keys::{Default, Key, POSITIVE, ValueKind, scenario_table};
use super::{Checker, ScenarioError};
use crate::math::Real;

scenario_table! {
    /// `[output]`.
    RawOutput = "output" {
        sample_interval: f64 => Key::new(POSITIVE, "s", Default::Number(0.01), "simulated time between samples");
        mcap: bool => Key::new(
            ValueKind::Boolean,
            "-",
            Default::Bool(true),
            "write runs/<run_id>/states.mcap for replay in Foxglove",
        );
    }
}

/// The sample interval [s] and whether to record MCAP.
pub(super) fn validate(
    ck: &Checker<'_>,
    raw: &mut RawOutput,
) -> Result<(Real, bool), ScenarioError> {
    Ok((
        ck.number(&RawOutput::sample_interval, &mut raw.sample_interval)?,
        ck.flag(&RawOutput::mcap, &mut raw.mcap)?,
    ))
}
