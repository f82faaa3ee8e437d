//! `[thread]`: the thread and its discretisation (MODEL.md §3, §5).

use super::keys::{Default, Key, NON_NEGATIVE, POSITIVE, ValueKind, choice, scenario_table};
use super::{Checker, ScenarioError};
use crate::model::{Boundary, Links, Thread, VelocityTurn};

scenario_table! {
    /// `[thread]`.
    RawThread = "thread" {
        length: f64 => Key::new(POSITIVE, "m", Default::Required, "thread length L");
        linear_density: f64 => Key::new(POSITIVE, "kg/m", Default::Required, "linear density rho_L");
        tip_mass: f64 => Key::new(NON_NEGATIVE, "kg", Default::Number(0.0), "tip mass m_k carried by node 1");
        nodes: i64 => Key::new(
            ValueKind::Integer { min: 2, max: 1_000_000 },
            "-",
            Default::Required,
            "number of nodes n (>= 2); l0 = L/(n-1)",
        );
        stiffness: f64 => Key::new(POSITIVE, "N/m", Default::Required, "link stiffness c");
        damping: f64 => Key::new(NON_NEGATIVE, "N*s/m", Default::Number(0.0), "link damping d");
        boundary: Boundary => Key::new(
            choice::<Boundary>(),
            "-",
            Default::Name("tangent"),
            "boundary-node link: \"tangent\" (to Q, growing rest length) or \"chord\" (to the next node on the bobbin)",
        );
        velocity_turn: VelocityTurn => Key::new(
            choice::<VelocityTurn>(),
            "-",
            Default::Name("follow"),
            "velocity turn at descent: \"follow\" (12) or \"none\"",
        );
        epsilon: f64 => Key::new(
            POSITIVE,
            "m",
            Default::Derived("1e-9*l0"),
            "below this distance from Q the boundary link points along -X (11)",
        );
        links: Links => Key::new(
            choice::<Links>(),
            "-",
            Default::Name("linear"),
            "linear: links carry tension and compression (the paper's); tension_only: a link whose tension would be negative carries nothing (a slack thread)",
        );
    }
}

/// The thread of `[thread]`.
pub(super) fn validate(ck: &Checker<'_>, raw: &mut RawThread) -> Result<Thread, ScenarioError> {
    let length = ck.number(&RawThread::length, &mut raw.length)?;
    let linear_density = ck.number(&RawThread::linear_density, &mut raw.linear_density)?;
    let tip_mass = ck.number(&RawThread::tip_mass, &mut raw.tip_mass)?;
    let nodes = ck.integer(&RawThread::nodes, &mut raw.nodes)? as usize;
    let stiffness = ck.number(&RawThread::stiffness, &mut raw.stiffness)?;
    let damping = ck.number(&RawThread::damping, &mut raw.damping)?;
    let epsilon = ck.number_or(
        &RawThread::epsilon,
        &mut raw.epsilon,
        Thread::default_epsilon(length, nodes),
    )?;
    Ok(Thread {
        length,
        linear_density,
        tip_mass,
        nodes,
        stiffness,
        damping,
        boundary: ck.choice(&RawThread::boundary, &mut raw.boundary)?,
        velocity_turn: ck.choice(&RawThread::velocity_turn, &mut raw.velocity_turn)?,
        links: ck.choice(&RawThread::links, &mut raw.links)?,
        epsilon,
    })
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::model::Thread;
    use crate::scenario::ScenarioFile;

    #[test]
    fn the_keys_defaults_are_the_models() {
        let text = "[thread]\nlength = 2.0\nlinear_density = 1e-3\nnodes = 5\nstiffness = 1e3\n\
                    [bobbin]\nradius = 0.01\nrate = 1.0\n";
        let scenario = ScenarioFile::parse(Path::new("t.toml"), text, &[])
            .and_then(|f| f.expand())
            .unwrap()
            .remove(0);
        assert_eq!(scenario.model.thread, Thread::new(2.0, 1e-3, 5, 1e3));
    }
}
