//! The cost of the right-hand side + RK4 per node per step, measured from the
//! exact free-unwind state at a chosen deployed fraction. `unspool bench` runs
//! it on the paper's heliogyro; `unspool plan` calibrates its estimates with it.

use std::time::Instant;

use crate::cases;
use crate::math::Real;
use crate::model::Model;
use crate::runner::{Simulation, Stepping};
use crate::stability::StabilityBounds;

/// Median wall time per node per step [ns] of `repeats` stretches of
/// `node_steps` node-steps (rounded to whole steps) of `model` at step `h` [s],
/// each starting at deployed fraction `deployed` (0 ≤ · < 1), stepped by
/// `stepping`. NaN if the implicit iteration fails.
pub fn step_cost(
    model: &Model,
    stepping: Stepping,
    h: Real,
    deployed: Real,
    node_steps: u64,
    repeats: usize,
) -> Real {
    let nodes = model.nodes();
    let end = model
        .full_deployment_time()
        .unwrap_or(1.0 / model.bobbin.law.max_rate().max(1e-9));
    let t0 = ((deployed * end) / h).floor() * h;
    let steps = (node_steps / nodes as u64).max(1);
    let mut samples: Vec<Real> = (0..repeats.max(1))
        .map(|_| {
            let state = cases::free_unwind_state(model, t0);
            let mut sim = Simulation::from_state(model, stepping, t0, state, 0);
            let started = Instant::now();
            for k in 1..=steps {
                if sim.step_to(t0 + k as Real * h).is_err() {
                    return Real::NAN;
                }
            }
            started.elapsed().as_secs_f64() * 1e9 / (steps as Real * nodes as Real)
        })
        .collect();
    samples.sort_by(Real::total_cmp);
    samples[samples.len() / 2]
}

/// What `unspool bench` measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchCase {
    /// With the spinning body (the paper's heliogyro), or the same blade in a fixed frame.
    pub spinning: bool,
    /// `None`: RK4 at its auto step; `Some(h)`: sdirk2 (exact descents, the
    /// law on the bobbin) at `h` [s].
    pub sdirk2_step: Option<Real>,
}

/// [`step_cost`] on the paper's blade (Table IV.1, c = 1e7 N/m, d = 1e−3 N·s/m)
/// with `nodes` nodes.
pub fn paper_step_cost(
    case: BenchCase,
    nodes: usize,
    deployed: Real,
    node_steps: u64,
    repeats: usize,
) -> Real {
    let mut model = cases::paper_heliogyro(nodes, 1e7, 1e-3);
    if !case.spinning {
        model.spacecraft = None;
    }
    let (stepping, h) = match case.sdirk2_step {
        None => (
            Stepping::REFERENCE,
            StabilityBounds::of(&model).auto_step(0.01),
        ),
        Some(h) => (
            Stepping {
                method: crate::integrator::Method::Sdirk2(crate::integrator::NewtonSettings {
                    tolerance: crate::scenario::DEFAULT_NEWTON_TOLERANCE,
                    max_iterations: 20,
                }),
                exact_descents: true,
                bobbin_nodes: crate::runner::BobbinNodes::Law,
            },
            h,
        ),
    };
    step_cost(&model, stepping, h, deployed, node_steps, repeats)
}
