//! RK4 stability bounds of the thread (MODEL.md §7).
//!
//! The links' stiffness and damping matrices have the same chain (Laplacian)
//! structure, so every mode of the linearised chain has `λ² + d·μ·λ + c·μ = 0`
//! for an eigenvalue `μ` [1/kg] of `M⁻¹·L` (`L` the chain's Laplacian).
//! Gershgorin bounds `μ ≤ μ_max = max(2/m_1, 4/m_int, 2·N·L0²/J_KA, 2·R²/I)`:
//! the tip has one link, an interior node two, the body (with a spacecraft)
//! one link per blade at the lever arm `L0`, and a dynamic reel one link at
//! its radius `R` (`I` the reel's inertia with the nodes that stay wound). The step is stable when `h·λ` lies in
//! RK4's region `|1 + z + z²/2 + z³/6 + z⁴/24| ≤ 1` for every `μ ∈ (0, μ_max]`.
//!
//! For `d = 0` that is `h ≤ 2√2/ω_max`, `ω_max = √(c·μ_max)`; for an overdamped
//! chain `h ≤ 2.785/(d·μ_max)`. MODEL.md's rules of thumb `h·ω_max ≲ 2.8`,
//! `ω_max ≈ 2·√(c/m_min)`, and `h·4d/m_min ≲ 2.7` are these two limits with
//! `μ_max ≈ 4/m_min`; they are reported alongside.

use crate::math::Real;
use crate::model::Model;

/// The fraction of the RK4 bound that `step = "auto"` uses.
///
/// The bound is for the linearised chain at its Gershgorin limit. The factor
/// leaves room for what the linearisation leaves out (centrifugal softening, the
/// Coriolis coupling, the velocity turn's kicks) and keeps the stiffest mode
/// well inside the region, where RK4 also damps it less.
pub const AUTO_SAFETY: Real = 0.8;

/// The stability figures of one model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StabilityBounds {
    /// Smallest mass of a node that can move freely [kg].
    pub m_min: Real,
    /// Gershgorin bound `μ_max` of `M⁻¹·L` [1/kg].
    pub mu_max: Real,
    /// Highest undamped angular frequency `√(c·μ_max)` [rad/s].
    pub omega_max: Real,
    /// MODEL.md's rule `2.8/ω_max` with `ω_max = 2·√(c/m_min)` [s].
    pub rule_of_thumb_spring: Real,
    /// MODEL.md's rule `2.7·m_min/(4d)` [s] (infinite without damping).
    pub rule_of_thumb_damping: Real,
    /// The largest stable RK4 step of the linearised chain [s].
    pub rk4_step: Real,
}

impl StabilityBounds {
    /// Computes the bounds for `model`.
    pub fn of(model: &Model) -> StabilityBounds {
        let n = model.nodes();
        let (c, d) = (model.thread.stiffness, model.thread.damping);
        let m_min = model.smallest_free_mass();
        let mut mu_max = 2.0 * model.inv_mass[0];
        if n > 2 {
            // interior nodes 2..n−1 (node n never leaves)
            let interior = model.inv_mass[1..n - 1]
                .iter()
                .copied()
                .fold(0.0, Real::max);
            mu_max = mu_max.max(4.0 * interior);
        }
        if let Some(sc) = &model.spacecraft {
            mu_max = mu_max.max(2.0 * sc.blades as Real * sc.hub_offset.powi(2) / sc.inertia);
        }
        if let Some(reel) = model.bobbin.law.reel() {
            // the reel, in its surface's length `R·φ`, a mass `I/R²` on the
            // boundary link, at its lightest: the last nodes wound
            let lightest = reel.inertia + model.wound_inertia[model.max_descended()];
            mu_max = mu_max.max(2.0 * model.winding.outer_radius.powi(2) / lightest);
        }
        let omega_max = (c * mu_max).sqrt();
        StabilityBounds {
            m_min,
            mu_max,
            omega_max,
            rule_of_thumb_spring: 2.8 / (2.0 * (c / m_min).sqrt()),
            rule_of_thumb_damping: if d > 0.0 {
                2.7 * m_min / (4.0 * d)
            } else {
                Real::INFINITY
            },
            rk4_step: largest_stable_step(c, d, mu_max).min(drag_bound(model)),
        }
    }

    /// The step `step = "auto"` uses: [`AUTO_SAFETY`] times the RK4 bound,
    /// shortened so that a whole number of steps fits in `sample_interval` [s].
    pub fn auto_step(&self, sample_interval: Real) -> Real {
        fit_to_interval(AUTO_SAFETY * self.rk4_step, sample_interval)
    }
}

/// RK4's bound [s] from a `linear_drag` medium: each node's velocity decays
/// at `k·share/m`, a real eigenvalue, stable while `h·k·share/m ≤ 2.785`
/// (RK4's real-axis limit); infinite without drag.
fn drag_bound(model: &Model) -> Real {
    let drag = model.damping_per_length();
    let fastest = (0..model.nodes() - 1)
        .map(|i| drag * model.share[i] * model.inv_mass[i])
        .fold(0.0, Real::max);
    if fastest > 0.0 {
        2.785 / fastest
    } else {
        Real::INFINITY
    }
}

/// `target` [s] shortened so that a whole number of steps fits in `interval` [s].
pub fn fit_to_interval(target: Real, interval: Real) -> Real {
    interval / (interval / target).ceil().max(1.0)
}

/// `|R(z)|²` of classic RK4 at `z = re + i·im`.
fn rk4_gain_squared(re: Real, im: Real) -> Real {
    // R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 by Horner in complex arithmetic.
    let coeffs = [1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0];
    let (mut a, mut b) = (0.0, 0.0);
    for k in coeffs {
        let (na, nb) = (a * re - b * im + k, a * im + b * re);
        a = na;
        b = nb;
    }
    a * a + b * b
}

/// Whether both roots `h·λ` of `λ² + d·μ·λ + c·μ = 0` are in RK4's region.
fn mode_is_stable(h: Real, c: Real, d: Real, mu: Real) -> bool {
    let half_damping = 0.5 * d * mu;
    let disc = half_damping * half_damping - c * mu;
    let roots = if disc < 0.0 {
        let im = (-disc).sqrt();
        [(-half_damping, im), (-half_damping, -im)]
    } else {
        let s = disc.sqrt();
        [(-half_damping + s, 0.0), (-half_damping - s, 0.0)]
    };
    roots
        .iter()
        .all(|&(re, im)| rk4_gain_squared(h * re, h * im) <= 1.0 + 1e-12)
}

/// The largest `h` [s] for which every mode `μ ∈ (0, μ_max]` is stable, by
/// bisection (the region is star-shaped towards the left half-plane where all
/// the roots lie).
fn largest_stable_step(c: Real, d: Real, mu_max: Real) -> Real {
    const MODES: usize = 256;
    // the fastest modes first: an unstable step is told at the first as a rule
    let stable = |h: Real| {
        (1..=MODES)
            .rev()
            .all(|k| mode_is_stable(h, c, d, mu_max * k as Real / MODES as Real))
    };
    // Both limits of the region bound h from above.
    let mut hi = 2.9 / (c * mu_max).sqrt();
    if d > 0.0 {
        hi = hi.min(2.8 / (d * mu_max));
    }
    let mut lo = 0.0;
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        // lo and hi adjacent: a halving moves neither, but for hi itself when
        // it is the untried first bracket and stable (then it is the bound)
        if mid >= hi {
            if stable(hi) {
                lo = hi;
            }
            break;
        }
        if mid <= lo {
            break;
        }
        if stable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undamped_limit_is_two_root_two_over_omega() {
        let h = largest_stable_step(1e6, 0.0, 4.0);
        let omega = (4e6f64).sqrt();
        assert!(
            (h * omega - 2.0 * 2f64.sqrt()).abs() < 1e-6,
            "{}",
            h * omega
        );
    }

    #[test]
    fn overdamped_limit_is_the_real_axis_bound() {
        // heavy damping: the fast root is ≈ −d·μ; RK4's real-axis limit is 2.7853
        let (c, d, mu) = (1.0, 1e3, 4.0);
        let h = largest_stable_step(c, d, mu);
        assert!((h * d * mu - 2.785_29).abs() < 1e-3, "{}", h * d * mu);
    }

    #[test]
    fn paper_case_bounds_match_the_rules_of_thumb() {
        let m = crate::model::cases::paper_heliogyro(20, 1e7, 1e-3);
        let b = StabilityBounds::of(&m);
        // with d small the RK4 bound is the spring rule with 2√2 in place of 2.8
        let ratio = b.rk4_step / b.rule_of_thumb_spring;
        assert!((ratio - 2.0 * 2f64.sqrt() / 2.8).abs() < 1e-3, "{ratio}");
        let auto = b.auto_step(0.01);
        assert!(auto <= AUTO_SAFETY * b.rk4_step && auto > 0.99 * AUTO_SAFETY * b.rk4_step);
        assert!(((0.01 / auto) - (0.01 / auto).round()).abs() < 1e-6);
    }

    #[test]
    fn a_strong_drag_medium_bounds_the_rk4_step() {
        let mut m = crate::model::cases::free_unwind(0.2, 30, crate::model::Boundary::Tangent);
        let free = StabilityBounds::of(&m).rk4_step;
        // interior nodes: share l0, mass ρ_L·l0, so the rate is k/ρ_L
        let k = 1e3;
        m.forces
            .push(crate::model::forces::Force::LinearDrag { coefficient: k });
        let bound = 2.785 * m.thread.linear_density / k;
        assert!(bound < free);
        let dragged = StabilityBounds::of(&m).rk4_step;
        assert!(
            (dragged - bound).abs() <= 1e-12 * bound,
            "{dragged} vs {bound}"
        );
    }
}
