//! The bobbin's rotation law `φ(t)` (MODEL.md §1): continuous,
//! non-decreasing, `φ(0) = 0`, with its derivatives and the inverse
//! `t(φ)` that locates the descent events; and the geometry of the thread
//! wound on it ([`Winding`]): one radius (the paper), or an Archimedean
//! spiral.

use crate::math::Real;
use crate::model::expression::Expression;
use crate::names::named_enum;

named_enum! {
    /// The kinds of [`BobbinLaw`], by their scenario names (`bobbin.law`).
    pub enum LawKind {
        Constant = "constant",
        Ramp = "ramp",
        Profile = "profile",
        Expression = "expression",
        PayoutSpeed = "payout_speed",
    }
}

/// The thread wound on the bobbin: an Archimedean spiral of `pitch` [m per
/// turn] whose innermost turn is on the core of radius `core_radius` [m],
/// unwound from the outside in; with `pitch = 0`, the paper's single radius.
/// Each turn is taken as a circle at the spiral's radius (its tangent leaves
/// the circle's by `atan(pitch/(2π·R))`, refused over 0.01 rad), so that
/// the thread leaves along `+X` at the top of the current turn,
/// `Q = (0, 0, R(φ))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Winding {
    /// Radius of the core, the innermost turn [m].
    pub core_radius: Real,
    /// Radial growth per turn [m].
    pub pitch: Real,
    /// Radius of the outermost turn, where the unwinding starts:
    /// `√(r² + pitch·L/π)` [m] (`r` when `pitch = 0`).
    pub outer_radius: Real,
    /// `pitch/(4π)` [m/rad]: `R(φ) = outer_radius − 2·growth·φ`.
    pub growth: Real,
}

impl Winding {
    /// A thread of `length` [m] wound with `pitch` [m per turn] on a core of
    /// `core_radius` [m].
    pub fn new(core_radius: Real, pitch: Real, length: Real) -> Winding {
        let outer_radius = if pitch == 0.0 {
            core_radius
        } else {
            (core_radius * core_radius + pitch * length / std::f64::consts::PI).sqrt()
        };
        Winding {
            core_radius,
            pitch,
            outer_radius,
            growth: pitch / (4.0 * std::f64::consts::PI),
        }
    }

    /// The radius [m] of the turn at `Q` once the bobbin has turned by `phi` [rad].
    #[inline(always)]
    pub fn radius(&self, phi: Real) -> Real {
        self.outer_radius - 2.0 * self.growth * phi
    }

    /// The rate [m/s] at which `Q` moves along `Z` at bobbin rate `phi_dot` [rad/s].
    #[inline(always)]
    pub fn radius_rate(&self, phi_dot: Real) -> Real {
        if self.growth == 0.0 {
            0.0
        } else {
            -2.0 * self.growth * phi_dot
        }
    }

    /// The thread paid out [m] between bobbin angles `from` and `to` [rad]:
    /// `∫ R dφ = (to − from)·(R_out − growth·(to + from))` (`r·(to − from)`
    /// at pitch 0), exact near `to = from`.
    #[inline(always)]
    pub fn paid_out_between(&self, from: Real, to: Real) -> Real {
        (to - from) * (self.outer_radius - self.growth * (to + from))
    }

    /// The thread wound [m]: `π·(R_out² − r²)/pitch` (infinite at pitch 0:
    /// the single radius holds any length).
    pub fn wound(&self) -> Real {
        if self.growth == 0.0 {
            Real::INFINITY
        } else {
            self.paid_out_between(0.0, self.core_angle())
        }
    }

    /// The bobbin angle [rad] at which the unwinding reaches the core
    /// (infinite at pitch 0: the radius never changes).
    pub fn core_angle(&self) -> Real {
        if self.growth == 0.0 {
            Real::INFINITY
        } else {
            (self.outer_radius - self.core_radius) / (2.0 * self.growth)
        }
    }

    /// The bobbin angle [rad] at which `length` [m] of thread has been paid
    /// out: the root of `R_out·φ − growth·φ² = length`, in the stable form.
    pub fn angle_of(&self, length: Real) -> Real {
        let r = self.outer_radius;
        2.0 * length / (r + (r * r - 4.0 * self.growth * length).max(0.0).sqrt())
    }
}

/// The bobbin's rotation law `φ(t)`: continuous, non-decreasing, `φ(0) = 0`.
#[derive(Debug, Clone, PartialEq)]
pub enum BobbinLaw {
    /// `φ = rate·t`, `rate` [rad/s] ≥ 0.
    Constant { rate: Real },
    /// `φ̇` rising linearly from 0 to `rate` [rad/s] over `ramp_time` [s], then constant.
    Ramp { rate: Real, ramp_time: Real },
    /// `φ̇` interpolated linearly in a table, `φ` its exact integral.
    Profile(RateProfile),
    /// `φ(t)` an expression; `φ̇`, `φ̈` its symbolic derivatives (by `exmex`).
    Expression(Box<PhiLaw>),
    /// The thread paid out at `speed` [m/s] > 0 from `winding`:
    /// `s(φ(t)) = speed·t`, `φ = 2·speed·t/(R_out + √(R_out² − 4·growth·speed·t))`.
    PayoutSpeed { speed: Real, winding: Winding },
}

/// A table of bobbin rates: `φ̇` linear between the points, held after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct RateProfile {
    /// Times [s], from 0, increasing.
    pub times: Vec<Real>,
    /// Rates [rad/s] ≥ 0 at those times.
    pub rates: Vec<Real>,
    /// `φ` [rad] at those times.
    phis: Vec<Real>,
}

impl RateProfile {
    /// The profile through `(times[k], rates[k])` (validated by the caller:
    /// `times[0] = 0`, increasing, rates finite and ≥ 0).
    pub fn new(times: Vec<Real>, rates: Vec<Real>) -> RateProfile {
        let mut phis = vec![0.0];
        for k in 1..times.len() {
            let dt = times[k] - times[k - 1];
            phis.push(phis[k - 1] + 0.5 * (rates[k - 1] + rates[k]) * dt);
        }
        RateProfile { times, rates, phis }
    }

    /// The segment holding `t` (`None`: after the last point).
    fn segment(&self, t: Real) -> Option<usize> {
        let k = self.times.partition_point(|&tk| tk <= t);
        (k < self.times.len()).then(|| k.max(1) - 1)
    }
}

/// `φ(t)` given as an expression, with its derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct PhiLaw {
    pub phi: Expression,
    pub phi_dot: Expression,
    pub phi_ddot: Expression,
    /// The largest `φ̇` [rad/s] over the run (sampled at validation).
    pub max_rate: Real,
}

/// `φ`, `φ̇`, `φ̈` at one instant [rad, rad/s, rad/s²].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BobbinKinematics {
    pub phi: Real,
    pub phi_dot: Real,
    pub phi_ddot: Real,
}

impl BobbinLaw {
    /// The first time after `t` [s] at which `φ̈` jumps (the end of a
    /// ramp, a point of a profile): an adaptive step ends there, so that
    /// no step holds a kink of `φ̇`.
    pub fn next_breakpoint(&self, t: Real) -> Option<Real> {
        match self {
            BobbinLaw::Constant { .. } | BobbinLaw::Expression(_) => None,
            // the reel empties: φ̈ drops to 0
            BobbinLaw::PayoutSpeed { speed, winding } => {
                let emptied = winding.wound() / speed;
                (emptied > t && emptied.is_finite()).then_some(emptied)
            }
            BobbinLaw::Ramp { ramp_time, .. } => (*ramp_time > t).then_some(*ramp_time),
            BobbinLaw::Profile(p) => p.times.iter().copied().find(|&tk| tk > t),
        }
    }

    /// The law's angle and its derivatives at time `t` [s].
    #[inline(always)]
    pub fn kinematics(&self, t: Real) -> BobbinKinematics {
        match self {
            BobbinLaw::Constant { rate } => BobbinKinematics {
                phi: rate * t,
                phi_dot: *rate,
                phi_ddot: 0.0,
            },
            BobbinLaw::Ramp { rate, ramp_time } => {
                if t < *ramp_time {
                    let a = rate / ramp_time;
                    BobbinKinematics {
                        phi: 0.5 * a * t * t,
                        phi_dot: a * t,
                        phi_ddot: a,
                    }
                } else {
                    BobbinKinematics {
                        phi: rate * (t - 0.5 * ramp_time),
                        phi_dot: *rate,
                        phi_ddot: 0.0,
                    }
                }
            }
            BobbinLaw::Profile(p) => match p.segment(t) {
                Some(k) => {
                    let slope = (p.rates[k + 1] - p.rates[k]) / (p.times[k + 1] - p.times[k]);
                    let tau = t - p.times[k];
                    BobbinKinematics {
                        phi: p.phis[k] + p.rates[k] * tau + 0.5 * slope * tau * tau,
                        phi_dot: p.rates[k] + slope * tau,
                        phi_ddot: slope,
                    }
                }
                None => {
                    let last = p.times.len() - 1;
                    BobbinKinematics {
                        phi: p.phis[last] + p.rates[last] * (t - p.times[last]),
                        phi_dot: p.rates[last],
                        phi_ddot: 0.0,
                    }
                }
            },
            BobbinLaw::Expression(e) => BobbinKinematics {
                phi: e.phi.eval(&[t]),
                phi_dot: e.phi_dot.eval(&[t]),
                phi_ddot: e.phi_ddot.eval(&[t]),
            },
            BobbinLaw::PayoutSpeed { speed, winding } if speed * t >= winding.wound() => {
                // the reel empty (a released thread flies on): the core's rate held
                let core = winding.core_radius;
                BobbinKinematics {
                    phi: winding.core_angle() + (speed * t - winding.wound()) / core,
                    phi_dot: speed / core,
                    phi_ddot: 0.0,
                }
            }
            BobbinLaw::PayoutSpeed { speed, winding } => {
                // φ̇ = v/R(φ), φ̈ = 2·growth·v·φ̇/R²
                let phi = winding.angle_of(speed * t);
                let radius = winding.radius(phi);
                let phi_dot = speed / radius;
                BobbinKinematics {
                    phi,
                    phi_dot,
                    phi_ddot: 2.0 * winding.growth * speed * phi_dot / (radius * radius),
                }
            }
        }
    }

    /// The first time [s] at which `φ(t) = angle` (≥ 0), or `None` if it is never reached.
    pub fn time_of_angle(&self, angle: Real) -> Option<Real> {
        if angle <= 0.0 {
            return Some(0.0);
        }
        match self {
            BobbinLaw::Constant { rate } => (*rate > 0.0).then(|| angle / rate),
            BobbinLaw::Ramp { rate, ramp_time } => {
                let ramped = 0.5 * rate * ramp_time;
                if angle <= ramped {
                    Some((2.0 * angle * ramp_time / rate).sqrt())
                } else {
                    (*rate > 0.0).then(|| ramp_time + (angle - ramped) / rate)
                }
            }
            BobbinLaw::Profile(p) => {
                for k in 0..p.times.len() - 1 {
                    if p.phis[k + 1] >= angle {
                        let slope = (p.rates[k + 1] - p.rates[k]) / (p.times[k + 1] - p.times[k]);
                        let rest = angle - p.phis[k];
                        let r0 = p.rates[k];
                        // φ_k + r0·τ + slope·τ²/2 = angle, in the stable form
                        let tau =
                            2.0 * rest / (r0 + (r0 * r0 + 2.0 * slope * rest).max(0.0).sqrt());
                        return Some(p.times[k] + tau);
                    }
                }
                let last = p.times.len() - 1;
                (p.rates[last] > 0.0)
                    .then(|| p.times[last] + (angle - p.phis[last]) / p.rates[last])
            }
            BobbinLaw::Expression(e) => {
                // φ is non-decreasing (checked at validation): bracket, then bisect
                let phi = |t: Real| e.phi.eval(&[t]);
                let mut hi = 1.0;
                while phi(hi) < angle || phi(hi).is_nan() {
                    hi *= 2.0;
                    if hi > 1e12 {
                        return None;
                    }
                }
                let mut lo = 0.0;
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if phi(mid) >= angle {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                    if hi - lo <= 1e-15 * hi {
                        break;
                    }
                }
                Some(hi)
            }
            BobbinLaw::PayoutSpeed { speed, winding } => {
                let core = winding.core_angle();
                Some(if angle <= core {
                    winding.paid_out_between(0.0, angle) / speed
                } else {
                    (winding.wound() + (angle - core) * winding.core_radius) / speed
                })
            }
        }
    }

    /// The largest `|φ̇|` [rad/s] the law reaches.
    pub fn max_rate(&self) -> Real {
        match self {
            BobbinLaw::Constant { rate } | BobbinLaw::Ramp { rate, .. } => rate.abs(),
            BobbinLaw::Profile(p) => p.rates.iter().copied().fold(0.0, Real::max),
            BobbinLaw::Expression(e) => e.max_rate,
            // fastest at the core
            BobbinLaw::PayoutSpeed { speed, winding } => speed / winding.core_radius,
        }
    }

    /// Which law this is.
    pub fn kind(&self) -> LawKind {
        match self {
            BobbinLaw::Constant { .. } => LawKind::Constant,
            BobbinLaw::Ramp { .. } => LawKind::Ramp,
            BobbinLaw::Profile(_) => LawKind::Profile,
            BobbinLaw::Expression(_) => LawKind::Expression,
            BobbinLaw::PayoutSpeed { .. } => LawKind::PayoutSpeed,
        }
    }
}
