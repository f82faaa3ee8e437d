//! The cost of the heliogyro right-hand side + RK4 per node per step, measured
//! on the paper's case (Table IV.1, c = 1e7 N/m, d = 1e−3 N·s/m) from the exact
//! free-unwind state at a chosen deployed fraction.

use std::time::Instant;

use crate::cases;
use crate::math::Real;
use crate::runner::Simulation;
use crate::stability::StabilityBounds;

/// One measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub nodes: usize,
    /// Deployed fraction of the thread at the start of the measurement.
    pub deployed: Real,
    /// Steps timed (per repeat).
    pub steps: u64,
    /// Median wall time per node per step over the repeats [ns].
    pub ns_per_node_step: Real,
}

/// Times `node_steps` node-steps (rounded to whole steps) of the paper's
/// heliogyro with `nodes` nodes, starting at deployed fraction `deployed`
/// (0 ≤ · < 1), `repeats` times; reports the median.
pub fn heliogyro_step_cost(
    nodes: usize,
    deployed: Real,
    node_steps: u64,
    repeats: usize,
) -> Measurement {
    let model = cases::paper_heliogyro(nodes, 1e7, 1e-3);
    let h = StabilityBounds::of(&model).auto_step(0.01);
    let t0 = ((deployed
        * model
            .full_deployment_time()
            .expect("the paper's bobbin turns"))
        / h)
        .floor()
        * h;
    let steps = (node_steps / nodes as u64).max(1);
    let mut samples: Vec<Real> = (0..repeats.max(1))
        .map(|_| {
            let mut sim =
                Simulation::from_state(&model, t0, cases::free_unwind_state(&model, t0), 0);
            let started = Instant::now();
            for k in 1..=steps {
                sim.step_to(t0 + k as Real * h);
            }
            let elapsed = started.elapsed().as_secs_f64();
            assert!(
                sim.state().first_non_finite().is_none(),
                "the benchmark run diverged"
            );
            elapsed * 1e9 / (steps as Real * nodes as Real)
        })
        .collect();
    samples.sort_by(Real::total_cmp);
    Measurement {
        nodes,
        deployed,
        steps,
        ns_per_node_step: samples[samples.len() / 2],
    }
}
