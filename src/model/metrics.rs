//! What a run reports (MODEL.md §9): instantaneous diagnostics of a state, and
//! the summary statistics of a run's samples.

use crate::math::{Real, Vec3, cross_z};
use crate::model::dynamics::{from_spin_axis, inertial_velocity};
use crate::model::state::State;
use crate::model::{Model, Spacecraft};

/// The angle `Δυ` (19) [rad] at `Q` (at bobbin angle `phi` [rad]: on a
/// spiral `Q` moves in) between the `X1` axis and the line from `Q` to `p`,
/// in `[0, π]`, and the signed in-plane lag `atan2(−y, x)` [rad] (positive
/// when the blade trails the spin). At `Q` itself (closer than `ε`) both are
/// 0: the thread leaves along `+X`.
pub fn delta_upsilon(model: &Model, phi: Real, p: &Vec3) -> (Real, Real) {
    let from_q = p - model.tangent_point(phi);
    let distance = from_q.norm();
    if distance < model.thread.epsilon {
        return (0.0, 0.0);
    }
    let angle = (p.x / distance).clamp(-1.0, 1.0).acos();
    (angle, (-p.y).atan2(p.x))
}

/// The model's angular momentum about the spin axis, inertial (MODEL.md §9)
/// [kg·m²/s]: `J_KA·Ω + N·Σ_{descended} m_i·[ρ_i × (v_i + Ω ẑ × ρ_i)]_z`.
pub fn angular_momentum(model: &Model, sc: &Spacecraft, state: &State, descended: usize) -> Real {
    let omega = state.spin_rate;
    let thread: Real = (0..descended)
        .map(|i| {
            let p = state.pos.get(i);
            let u = inertial_velocity(sc, &p, &state.vel.get(i), omega);
            model.mass[i] * cross_z(&from_spin_axis(sc, &p), &u)
        })
        .sum();
    sc.inertia * omega + sc.blades as Real * thread
}

/// The change of the blades' angular momentum about the spin axis,
/// `N·Σ_{descended} m_i·[ρ_i × u_i]_z` of [`angular_momentum`] (the body's
/// `J·Ω` left out), linearised in a change `d_pos`, `d_vel` [m, m/s] of
/// the descended nodes at a fixed spin rate: `N·Σ m_i·[δρ_i × u_i + ρ_i ×
/// (δv_i + Ω ẑ × δρ_i)]_z` [kg·m²/s]; and its scale, `J·|Ω| + N·Σ
/// m_i·|ρ_i|·|u_i|` (at least `|H|`). A node's velocity change counts by
/// its mass and its distance from the axis, and only across `ρ`: the stiff
/// links' axial vibration along a radial blade does not count.
pub fn thread_angular_momentum_change(
    model: &Model,
    sc: &Spacecraft,
    state: &State,
    (d_pos, d_vel): (&[Vec3], &[Vec3]),
    descended: usize,
) -> (Real, Real) {
    let omega = state.spin_rate;
    let (mut change, mut scale) = (0.0, 0.0);
    for i in 0..descended {
        let p = state.pos.get(i);
        let rho = from_spin_axis(sc, &p);
        let u = inertial_velocity(sc, &p, &state.vel.get(i), omega);
        let (dp, dv) = (d_pos[i], d_vel[i]);
        let du = Vec3::new(dv.x - omega * dp.y, dv.y + omega * dp.x, dv.z);
        let m = model.mass[i];
        change += m * (cross_z(&dp, &u) + cross_z(&rho, &du));
        scale += m * rho.norm() * u.norm();
    }
    let blades = sc.blades as Real;
    (blades * change, sc.inertia * omega.abs() + blades * scale)
}

/// The paper's check (18) [rad/s]: the spin rate with the blades out to
/// `deployed` [m], rigid and straight, for the initial angular momentum `h0`.
pub fn spin_rate_eq18(model: &Model, sc: &Spacecraft, h0: Real, deployed: Real) -> Real {
    let outer = sc.hub_offset + deployed;
    let blade = model.thread.linear_density * (outer.powi(3) - sc.hub_offset.powi(3)) / 3.0
        + model.thread.tip_mass * outer * outer;
    h0 / (sc.inertia + sc.blades as Real * blade)
}

/// The largest distance [m] of a descended node from the line it left along,
/// `y = 0, z = r` (on a spiral, `z` = its turn's radius).
pub fn max_offline(model: &Model, state: &State, descended: usize) -> Real {
    (0..descended)
        .map(|i| state.pos.y()[i].hypot(state.pos.z()[i] - model.node_radius[i]))
        .fold(0.0, Real::max)
}

/// A series of `run` against `reference` on the run's sample times, each a
/// list of `(t [s], value)` in time order (the reference interpolated
/// linearly between its samples): the RMS and the largest difference (in
/// the values' unit) and the samples compared (`None` if none could be).
pub fn compare_series(
    run: &[(Real, Real)],
    reference: &[(Real, Real)],
) -> Option<(Real, Real, usize)> {
    let (mut sum_sq, mut max, mut count) = (0.0, 0.0 as Real, 0usize);
    let mut k = 0;
    for &(t, dv) in run {
        while k + 1 < reference.len() && reference[k + 1].0 < t {
            k += 1;
        }
        let Some(&(t0, a0)) = reference.get(k) else {
            break;
        };
        let Some(&(t1, a1)) = reference.get(k + 1) else {
            // the last reference sample: compare only at its own time
            if (t - t0).abs() <= 1e-9 * t0.abs().max(1.0) {
                let e = dv - a0;
                sum_sq += e * e;
                max = max.max(e.abs());
                count += 1;
            }
            continue;
        };
        if t < t0 || t > t1 {
            continue;
        }
        // weights, not a0 + (a1 − a0)·w: exact at both ends, so that a run
        // on the reference's own times (the reference itself) differs by 0
        let w = (t - t0) / (t1 - t0);
        let reference_dv = a0 * (1.0 - w) + a1 * w;
        let e = dv - reference_dv;
        sum_sq += e * e;
        max = max.max(e.abs());
        count += 1;
    }
    (count > 0).then(|| ((sum_sq / count as Real).sqrt(), max, count))
}

/// Statistics of the angle `Δυ` over a run's samples (MODEL.md §9).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AngleStats {
    /// `Δυ` at the last sample [rad].
    pub last: Option<Real>,
    /// Mean of `Δυ` over the samples after the transient [rad].
    pub mean: Option<Real>,
    /// Largest `Δυ` after the transient [rad].
    pub max: Option<Real>,
    /// Largest `|Δυ − Δῡ|` [rad] after the transient, where a full centred window fits.
    pub amplitude_max: Option<Real>,
    /// That amplitude as a fraction of the moving average `Δῡ` at the same sample.
    pub amplitude_rel: Option<Real>,
}

/// Computes [`AngleStats`] from samples `(t [s], Δυ [rad])` in time order.
///
/// `Δῡ(t)` is the mean of the samples in `[t − W/2, t + W/2]` (`W` =
/// `window` [s]); it is used only where that window lies inside the run, and
/// only for `t ≥ transient` [s]. Mean and maximum are taken over `t ≥ transient`.
pub fn angle_stats(samples: &[(Real, Real)], window: Real, transient: Real) -> AngleStats {
    let Some(&(t_last, last)) = samples.last() else {
        return AngleStats::default();
    };
    let settled: Vec<Real> = samples
        .iter()
        .filter(|(t, _)| *t >= transient)
        .map(|&(_, a)| a)
        .collect();
    let (mean, max) = if settled.is_empty() {
        (None, None)
    } else {
        (
            Some(settled.iter().sum::<Real>() / settled.len() as Real),
            Some(settled.iter().copied().fold(Real::NEG_INFINITY, Real::max)),
        )
    };

    // Centred moving average by a sliding window over the samples.
    let t_first = samples[0].0;
    let half = 0.5 * window;
    let (mut lo, mut hi, mut sum) = (0usize, 0usize, 0.0);
    let mut best: Option<(Real, Real)> = None;
    for &(t, a) in samples {
        if t < transient || t - half < t_first || t + half > t_last {
            continue;
        }
        while hi < samples.len() && samples[hi].0 <= t + half {
            sum += samples[hi].1;
            hi += 1;
        }
        while samples[lo].0 < t - half {
            sum -= samples[lo].1;
            lo += 1;
        }
        let average = sum / (hi - lo) as Real;
        let amplitude = (a - average).abs();
        if best.is_none_or(|(b, _)| amplitude > b) {
            best = Some((amplitude, average));
        }
    }
    AngleStats {
        last: Some(last),
        mean,
        max,
        amplitude_max: best.map(|(a, _)| a),
        amplitude_rel: best.and_then(|(a, avg)| (avg != 0.0).then_some(a / avg)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::cases;

    #[test]
    fn the_thread_angular_momentum_change_is_the_derivative_of_the_angular_momentum() {
        // the paper's heliogyro half deployed, its nodes moved off the free
        // unwind by a kink and a swing; a change of size eps: H's difference
        // less the linear change is of order eps^2, so relative to the linear
        // change it falls tenfold for eps / 10 (a wrong term would leave it)
        let model = cases::paper_heliogyro(20, 1e7, 1e-3);
        let sc = model
            .spacecraft
            .as_ref()
            .expect("a heliogyro has a spacecraft");
        let t = 70.0;
        let mut state = cases::free_unwind_state(&model, t);
        let descended = model.descended_at(model.bobbin.law.kinematics(t).phi);
        assert!(descended > 5, "{descended} nodes off");
        for i in 0..descended {
            let k = i as Real;
            let p = state.pos.get(i) + Vec3::new(0.0, 0.1 * (0.7 * k).sin(), 0.02 * k.cos());
            let v = state.vel.get(i) + Vec3::new(0.3 * k.cos(), -0.2, 0.05 * k);
            state.pos.set(i, p);
            state.vel.set(i, v);
        }
        let d_pos: Vec<Vec3> = (0..descended)
            .map(|i| Vec3::new(1.0, -0.5 * i as Real, 0.3))
            .collect();
        let d_vel: Vec<Vec3> = (0..descended)
            .map(|i| Vec3::new(-0.2 * i as Real, 2.0, 0.7))
            .collect();
        let h0 = angular_momentum(&model, sc, &state, descended);
        let (unit, scale) =
            thread_angular_momentum_change(&model, sc, &state, (&d_pos, &d_vel), descended);
        assert!(
            scale >= h0.abs() && unit != 0.0,
            "{scale} against |H| = {h0}, {unit}"
        );
        let remainder = |eps: Real| {
            let mut moved = state.clone();
            for i in 0..descended {
                moved.pos.set(i, state.pos.get(i) + d_pos[i] * eps);
                moved.vel.set(i, state.vel.get(i) + d_vel[i] * eps);
            }
            let difference = angular_momentum(&model, sc, &moved, descended) - h0;
            (difference - unit * eps).abs() / (unit * eps).abs()
        };
        let (coarse, fine) = (remainder(1e-3), remainder(1e-4));
        assert!(
            coarse < 1e-2 && fine < 0.15 * coarse,
            "relative remainders {coarse:e} (eps 1e-3), {fine:e} (1e-4)"
        );
    }

    #[test]
    fn a_series_is_compared_with_the_reference_interpolated_at_its_times() {
        // reference Δυ = 2t sampled every 0.1 s; a run at 0.25-s samples of 2t + 0.5
        let reference: Vec<(Real, Real)> = (0..=10)
            .map(|k| (k as Real * 0.1, 0.2 * k as Real))
            .collect();
        let run: Vec<(Real, Real)> = (0..=4)
            .map(|k| (k as Real * 0.25, 0.5 * k as Real + 0.5))
            .collect();
        let (rms, max, n) = compare_series(&run, &reference).unwrap();
        assert_eq!(n, 5);
        assert!((rms - 0.5).abs() < 1e-12 && (max - 0.5).abs() < 1e-12);
        assert_eq!(compare_series(&[(0.5, 1.0)], &reference).unwrap().2, 1);
    }

    #[test]
    fn a_series_against_itself_differs_by_nothing() {
        // values whose linear interpolation a0 + (a1 − a0)·1 is not a1 in f64
        let series: Vec<(Real, Real)> = (0..=200)
            .map(|k| {
                (
                    k as Real * 0.01,
                    (k as Real * 0.37).sin() * 13.1 + 1.0 / 3.0,
                )
            })
            .collect();
        assert_eq!(compare_series(&series, &series), Some((0.0, 0.0, 201)));
    }

    #[test]
    fn amplitude_of_a_sine_about_a_constant_is_its_amplitude() {
        // Δυ = 0.3 + 0.01·sin(2π t / 0.5): the window (1 s) holds whole periods,
        // so the moving average is 0.3 and the amplitude 0.01.
        let samples: Vec<(Real, Real)> = (0..=4000)
            .map(|k| {
                let t = k as Real * 0.005;
                (t, 0.3 + 0.01 * (2.0 * std::f64::consts::PI * t / 0.5).sin())
            })
            .collect();
        let s = angle_stats(&samples, 1.0, 1.0);
        assert!((s.mean.unwrap() - 0.3).abs() < 1e-4);
        assert!((s.amplitude_max.unwrap() - 0.01).abs() < 1e-4);
        assert!((s.amplitude_rel.unwrap() - 0.01 / 0.3).abs() < 1e-3);
        assert!((s.max.unwrap() - 0.31).abs() < 1e-6);
    }

    #[test]
    fn no_window_fits_gives_no_amplitude() {
        let samples = [(0.0, 0.1), (0.5, 0.2)];
        let s = angle_stats(&samples, 10.0, 0.0);
        assert_eq!(s.amplitude_max, None);
        assert_eq!(s.last, Some(0.2));
    }
}
