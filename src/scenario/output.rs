//! `[output]`: what each run writes.

use super::keys::{Default, Key, POSITIVE, ValueKind, choice, scenario_table};
use super::{Checker, ScenarioError};
use crate::math::Real;
use crate::names::named_enum;

named_enum! {
    /// How the chunks of `states.mcap` are compressed (`output.mcap_compression`).
    pub enum McapCodec {
        /// Zstandard at `output.mcap_zstd_level`.
        Zstd = "zstd",
        /// LZ4 frames, the crate's fast mode.
        Lz4 = "lz4",
        /// Uncompressed chunks.
        None = "none",
    }
}

/// `output.mcap_zstd_level` by default: of the levels measured on the
/// paper's heliogyro (README, "Recording"), the fastest whose file is within
/// a few per cent of the smallest.
pub const DEFAULT_ZSTD_LEVEL: i64 = 1;

/// How `states.mcap` is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct McapSettings {
    pub codec: McapCodec,
    /// The zstd level (1 ..= 19; unused by the other codecs).
    pub zstd_level: u32,
}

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
        nodes: bool => Key::new(
            ValueKind::Boolean,
            "-",
            Default::Bool(false),
            "write runs/<run_id>/nodes.parquet: every node's state and link tension at every sample, one row each (off by default: at n = 20 about as many bytes as states.mcap, README \"Outputs\")",
        )
        // its last part is thread.nodes' summary column; whether the table is
        // there is in the run's folder
        .no_column();
        mcap_compression: McapCodec => Key::new(
            choice::<McapCodec>(),
            "-",
            Default::Name("zstd"),
            "compression of the MCAP chunks: zstd (at mcap_zstd_level), lz4, or none",
        );
        mcap_zstd_level: i64 => Key::new(
            ValueKind::Integer { min: 1, max: 19 },
            "-",
            Default::Integer(DEFAULT_ZSTD_LEVEL),
            "zstd level of the MCAP chunks (only with mcap_compression = \"zstd\"): higher is smaller and slower",
        );
    }
}

/// The sample interval [s], how MCAP is recorded (`None`: not at all) and
/// whether the node states are written as a table.
/// The MCAP keys a run does not use are dropped from its resolved form (as
/// the Newton keys are for `rk4`), so they neither split its run id nor fill
/// a summary column.
pub(super) fn validate(
    ck: &Checker<'_>,
    raw: &mut RawOutput,
) -> Result<(Real, Option<McapSettings>, bool), ScenarioError> {
    let sample_interval = ck.number(&RawOutput::sample_interval, &mut raw.sample_interval)?;
    let nodes = ck.flag(&RawOutput::nodes, &mut raw.nodes)?;
    if !ck.flag(&RawOutput::mcap, &mut raw.mcap)? {
        raw.mcap_compression = None;
        raw.mcap_zstd_level = None;
        return Ok((sample_interval, None, nodes));
    }
    let codec = ck.choice(&RawOutput::mcap_compression, &mut raw.mcap_compression)?;
    let zstd_level = if codec == McapCodec::Zstd {
        ck.integer(&RawOutput::mcap_zstd_level, &mut raw.mcap_zstd_level)? as u32
    } else {
        raw.mcap_zstd_level = None;
        0
    };
    Ok((
        sample_interval,
        Some(McapSettings { codec, zstd_level }),
        nodes,
    ))
}
