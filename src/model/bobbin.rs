//! The bobbin's rotation law `φ(t)` (MODEL.md §1): continuous,
//! non-decreasing, `φ(0) = 0`, with its derivatives and the inverse
//! `t(φ)` that locates the descent events; and the geometry of the thread
//! wound on it ([`Winding`]): one radius (the paper), or an Archimedean
//! spiral.

use crate::math::Real;
use crate::model::expression::Expression;
use crate::model::jet::Jet;
use crate::names::named_enum;

named_enum! {
    /// The kinds of [`BobbinLaw`], by their scenario names (`bobbin.law`).
    pub enum LawKind {
        Constant = "constant",
        Ramp = "ramp",
        Profile = "profile",
        Expression = "expression",
        PayoutSpeed = "payout_speed",
        Dynamic = "dynamic",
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
    /// `φ(t)` an expression; `φ̇`, `φ̈` by automatic differentiation.
    Expression(Box<PhiLaw>),
    /// The thread paid out from `winding` at the speeds [m/s] of `speeds`
    /// (one point: a constant speed): `s(φ(t)) = ∫ v dt`, `φ` the root of
    /// `R_out·φ − growth·φ² = s`, `2·s/(R_out + √(R_out² − 4·growth·s))`.
    PayoutSpeed {
        speeds: RateProfile,
        winding: Winding,
    },
    /// The reel a body of its own: `φ`, `φ̇` are state variables (the run's
    /// state holds them); see [`Reel`].
    Dynamic(Box<Reel>),
}

/// The names a reel's torque expression may use, in this order: time [s],
/// the bobbin angle [rad] and rate [rad/s], the boundary link's tension [N].
pub const TORQUE_INPUTS: [&str; 4] = ["t", "phi", "phi_dot", "tension"];

/// A reel driven or braked by a torque (`bobbin.law = "dynamic"`):
/// `(I + I_w)·φ̈ = τ(t, φ, φ̇, T) + Q`, `I_w` the wound thread's inertia (the
/// nodes on the bobbin, each on its turn), `Q` the boundary link's
/// generalised force on `φ` ([`crate::model::links::boundary_reel_torque`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Reel {
    /// The empty reel's moment of inertia about its axis [kg·m²] (> 0).
    pub inertia: Real,
    /// `φ̇(0)` [rad/s] (≥ 0).
    pub initial_rate: Real,
    /// The torque `τ` [N·m] on the reel about its axis, positive unwinding,
    /// an expression of [`TORQUE_INPUTS`] and the constants.
    pub torque: Expression,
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

    /// A profile holding `value` from t = 0 on.
    pub fn constant(value: Real) -> RateProfile {
        RateProfile::new(vec![0.0], vec![value])
    }

    /// The segment holding `t` (`None`: after the last point).
    fn segment(&self, t: Real) -> Option<usize> {
        let k = self.times.partition_point(|&tk| tk <= t);
        (k < self.times.len()).then(|| k.max(1) - 1)
    }

    /// At time `t` [s]: the integral from 0, the value and its slope (as
    /// `φ`, `φ̇`, `φ̈` of a rate profile).
    #[inline(always)]
    pub fn at(&self, t: Real) -> BobbinKinematics {
        match self.segment(t) {
            Some(k) => {
                let slope =
                    (self.rates[k + 1] - self.rates[k]) / (self.times[k + 1] - self.times[k]);
                let tau = t - self.times[k];
                BobbinKinematics {
                    phi: self.phis[k] + self.rates[k] * tau + 0.5 * slope * tau * tau,
                    phi_dot: self.rates[k] + slope * tau,
                    phi_ddot: slope,
                }
            }
            None => {
                let last = self.times.len() - 1;
                BobbinKinematics {
                    phi: self.phis[last] + self.rates[last] * (t - self.times[last]),
                    phi_dot: self.rates[last],
                    phi_ddot: 0.0,
                }
            }
        }
    }

    /// The first time [s] at which the integral reaches `integral` (> 0),
    /// `None` if never.
    pub fn time_of(&self, integral: Real) -> Option<Real> {
        for k in 0..self.times.len() - 1 {
            if self.phis[k + 1] >= integral {
                let slope =
                    (self.rates[k + 1] - self.rates[k]) / (self.times[k + 1] - self.times[k]);
                let rest = integral - self.phis[k];
                let r0 = self.rates[k];
                // φ_k + r0·τ + slope·τ²/2 = integral, in the stable form
                let tau = 2.0 * rest / (r0 + (r0 * r0 + 2.0 * slope * rest).max(0.0).sqrt());
                return Some(self.times[k] + tau);
            }
        }
        let last = self.times.len() - 1;
        (self.rates[last] > 0.0)
            .then(|| self.times[last] + (integral - self.phis[last]) / self.rates[last])
    }

    /// The largest value.
    pub fn max(&self) -> Real {
        self.rates.iter().copied().fold(0.0, Real::max)
    }
}

/// `φ(t)` given as an expression, evaluated on jets for `φ̇` and `φ̈`.
#[derive(Debug, Clone, PartialEq)]
pub struct PhiLaw {
    pub phi: Expression<Jet>,
    /// The largest `φ̇` [rad/s] over the run (sampled at validation).
    pub max_rate: Real,
}

impl PhiLaw {
    /// `φ`, `φ̇` and `φ̈` at `t` [s].
    pub fn at(&self, t: Real) -> BobbinKinematics {
        let jet = self.phi.eval(&[Jet::variable(t)]);
        BobbinKinematics {
            phi: jet.value,
            phi_dot: jet.first,
            phi_ddot: jet.second,
        }
    }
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
            BobbinLaw::Constant { .. } | BobbinLaw::Expression(_) | BobbinLaw::Dynamic(_) => None,
            // the profile's points, and where the reel empties (φ̈ jumps)
            BobbinLaw::PayoutSpeed { speeds, winding } => {
                let point = speeds.times.iter().copied().find(|&tk| tk > t);
                let emptied = winding
                    .wound()
                    .is_finite()
                    .then(|| speeds.time_of(winding.wound()))
                    .flatten()
                    .filter(|&te| te > t);
                match (point, emptied) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, b) => a.or(b),
                }
            }
            BobbinLaw::Ramp { ramp_time, .. } => (*ramp_time > t).then_some(*ramp_time),
            BobbinLaw::Profile(p) => p.times.iter().copied().find(|&tk| tk > t),
        }
    }

    /// The law's angle and its derivatives at time `t` [s]. A dynamic reel
    /// has no law: this is then its motion without torques, `φ̇(0)` held —
    /// right at `t = 0` (the initial conditions), a scale after; the run
    /// takes `φ`, `φ̇` from its state ([`crate::model::Model::bobbin_at`]).
    #[inline(always)]
    pub fn kinematics(&self, t: Real) -> BobbinKinematics {
        match self {
            BobbinLaw::Constant { rate } => BobbinKinematics {
                phi: rate * t,
                phi_dot: *rate,
                phi_ddot: 0.0,
            },
            BobbinLaw::Dynamic(reel) => BobbinKinematics {
                phi: reel.initial_rate * t,
                phi_dot: reel.initial_rate,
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
            BobbinLaw::Profile(p) => p.at(t),
            BobbinLaw::Expression(e) => e.at(t),
            BobbinLaw::PayoutSpeed { speeds, winding } => {
                let paid = speeds.at(t);
                let (s, v, dv) = (paid.phi, paid.phi_dot, paid.phi_ddot);
                if s >= winding.wound() {
                    // the reel empty (a released thread flies on): the core's radius held
                    let core = winding.core_radius;
                    return BobbinKinematics {
                        phi: winding.core_angle() + (s - winding.wound()) / core,
                        phi_dot: v / core,
                        phi_ddot: dv / core,
                    };
                }
                // φ̇ = v/R(φ), φ̈ = v̇/R + 2·growth·v·φ̇/R²
                let phi = winding.angle_of(s);
                let radius = winding.radius(phi);
                let phi_dot = v / radius;
                BobbinKinematics {
                    phi,
                    phi_dot,
                    phi_ddot: dv / radius + 2.0 * winding.growth * v * phi_dot / (radius * radius),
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
            // decided by the run
            BobbinLaw::Dynamic(_) => None,
            BobbinLaw::Ramp { rate, ramp_time } => {
                let ramped = 0.5 * rate * ramp_time;
                if angle <= ramped {
                    Some((2.0 * angle * ramp_time / rate).sqrt())
                } else {
                    (*rate > 0.0).then(|| ramp_time + (angle - ramped) / rate)
                }
            }
            BobbinLaw::Profile(p) => p.time_of(angle),
            BobbinLaw::Expression(e) => {
                // φ is non-decreasing (checked at validation): bracket, then bisect
                let phi = |t: Real| e.at(t).phi;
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
            BobbinLaw::PayoutSpeed { speeds, winding } => {
                let core = winding.core_angle();
                speeds.time_of(if angle <= core {
                    winding.paid_out_between(0.0, angle)
                } else {
                    winding.wound() + (angle - core) * winding.core_radius
                })
            }
        }
    }

    /// The reel, when the law is `"dynamic"`.
    #[inline(always)]
    pub fn reel(&self) -> Option<&Reel> {
        match self {
            BobbinLaw::Dynamic(reel) => Some(reel),
            _ => None,
        }
    }

    /// Whether `φ(t)` is prescribed (every law but a dynamic reel's): the
    /// nodes on the bobbin then move as the law says, whatever the state.
    pub fn is_prescribed(&self) -> bool {
        self.reel().is_none()
    }

    /// The largest `|φ̇|` [rad/s] the law reaches.
    pub fn max_rate(&self) -> Real {
        match self {
            BobbinLaw::Constant { rate } | BobbinLaw::Ramp { rate, .. } => rate.abs(),
            // not known before the run: the initial rate, as a scale
            BobbinLaw::Dynamic(reel) => reel.initial_rate,
            BobbinLaw::Profile(p) => p.max(),
            BobbinLaw::Expression(e) => e.max_rate,
            // fastest at the core
            BobbinLaw::PayoutSpeed { speeds, winding } => speeds.max() / winding.core_radius,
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
            BobbinLaw::Dynamic(_) => LawKind::Dynamic,
        }
    }
}
