//! `nodes.parquet`: one row per node per sample of a run.

use std::sync::Arc;

use super::columns::{Cell, Column, Kind, f, float, int, opt};
use crate::output::proto::NODE_GROUP;

/// A node at a sample, as written to `nodes.parquet`.
pub struct NodeRow {
    pub run_id: Arc<str>,
    /// The sample's index in the run, from 0 (as in `timeseries.parquet`).
    pub sample: u64,
    /// Time [s].
    pub t: f64,
    /// The node, 1 (the tip) to n.
    pub node: u64,
    pub group: i32,
    /// Position [m] and velocity [m/s] in the bobbin frame.
    pub pos: [f64; 3],
    pub vel: [f64; 3],
    /// The tension of the node's link towards the bobbin [N] (`None` on the bobbin).
    pub tension: Option<f64>,
}

/// The names of the node groups in `nodes.parquet`, of `proto::NODE_GROUP` in its order.
pub(super) const GROUP_NAMES: [&str; 3] = ["bobbin", "boundary", "free"];

/// The columns of `nodes.parquet`.
pub fn nodes_columns() -> Vec<Column<NodeRow>> {
    type R = NodeRow;
    let groups = GROUP_NAMES
        .iter()
        .zip(NODE_GROUP)
        .map(|(name, (_, value, _))| format!("{name} ({value} in /thread/nodes)"))
        .collect::<Vec<_>>()
        .join(", ");
    vec![
        Column::new(
            "run_id",
            Kind::Utf8,
            "-",
            "the run (as in summary.parquet)",
            |r: &R| Cell::Shared(r.run_id.clone()),
        ),
        Column::new(
            "sample",
            Kind::Int64,
            "-",
            "the sample's index in the run, from 0 (as in timeseries.parquet)",
            |r: &R| int(r.sample),
        ),
        float("t", "s", "simulated time", |r: &R| f(r.t)),
        Column::new(
            "node",
            Kind::Int64,
            "-",
            "the node, 1 (the tip) to n, as metrics.node counts them",
            |r: &R| int(r.node),
        ),
        Column::new(
            "group",
            Kind::Dictionary,
            "-",
            format!("the node's group of MODEL.md section 4: {groups}"),
            |r: &R| {
                let index = NODE_GROUP.iter().position(|(_, v, _)| *v == r.group);
                Cell::Name(index.map_or("", |i| GROUP_NAMES[i]))
            },
        ),
        float("x", "m", "position x in the bobbin frame", |r: &R| {
            f(r.pos[0])
        }),
        float("y", "m", "position y", |r: &R| f(r.pos[1])),
        float("z", "m", "position z", |r: &R| f(r.pos[2])),
        float(
            "vx",
            "m/s",
            "velocity x relative to the bobbin frame",
            |r: &R| f(r.vel[0]),
        ),
        float("vy", "m/s", "velocity y", |r: &R| f(r.vel[1])),
        float("vz", "m/s", "velocity z", |r: &R| f(r.vel[2])),
        float(
            "tension",
            "N",
            "axial force of the node's link towards the bobbin, positive in tension: to the next node for a free node, to Q for the boundary node (null on the bobbin, and for the root once every node is off; between adaptive steps linear between the step ends', as boundary_tension)",
            |r: &R| opt(r.tension),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_groups_are_named_as_the_protobuf_enum_names_them() {
        let names: Vec<String> = crate::output::proto::NODE_GROUP
            .iter()
            .map(|(name, _, _)| name.to_lowercase())
            .collect();
        assert_eq!(names, GROUP_NAMES);
    }
}
