//! `[bobbin]`: the winding radius and the rotation law `φ(t)` (MODEL.md §1).

use super::keys::{Default, Key, NON_NEGATIVE, POSITIVE, ValueKind, choice, scenario_table};
use super::{Checker, ScenarioError};
use crate::math::Real;
use crate::model::expression::Expression;
use crate::model::{
    BobbinKinematics, BobbinLaw, LawKind, PhiLaw, RateProfile, Reel, TORQUE_INPUTS, Winding,
};

scenario_table! {
    /// `[bobbin]`.
    RawBobbin = "bobbin" {
        radius: f64 => Key::new(
            POSITIVE,
            "m",
            Default::Required,
            "winding radius r; with a pitch, the core's (the innermost turn's): the outer radius is then sqrt(r^2 + pitch*L/pi)",
        );
        pitch: f64 => Key::new(
            NON_NEGATIVE,
            "m",
            Default::Number(0.0),
            "radial growth of the winding per turn (the film's thickness): the thread is an Archimedean spiral on a core of radius r, unwound from the outside in, each node on its own turn, Q at the top of the turn unwinding; 0: one radius, the paper's model (left out of the resolved scenario when 0)",
        )
        .no_column();
        law: LawKind => Key::new(
            choice::<LawKind>(),
            "-",
            Default::Name("constant"),
            "the bobbin law phi(t): constant (phi = rate*t), ramp (rate rising linearly over ramp_time, then constant), profile (rate interpolated in a table, phi its exact integral), expression (phi given, phi' and phi'' by automatic differentiation: phi evaluated on second-order jets), payout_speed (the thread paid out at bobbin.speed: s(phi(t)) = speed*t, phi in closed form), dynamic (the reel a body: phi and phi_dot integrated from its inertia, bobbin.torque and the thread's pull); it must be non-decreasing",
        );
        rate: f64 => Key::new(
            NON_NEGATIVE,
            "rad/s",
            Default::RequiredWhen("for constant and ramp"),
            "constant: the rate; ramp: the top rate; dynamic: the initial rate (default 0)",
        )
        .no_column();
        inertia: f64 => Key::new(
            POSITIVE,
            "kg*m^2",
            Default::RequiredWhen("for dynamic"),
            "dynamic: the empty reel's moment of inertia about its axis (the wound thread's is added, node by node on its turn)",
        )
        // `inertia` is the spacecraft's column
        .column("reel_inertia");
        torque: String => Key::new(
            ValueKind::Text,
            "N*m",
            Default::Text("0"),
            "dynamic: the torque on the reel about its axis, positive unwinding: an expression of t, phi, phi_dot, tension (the boundary link's, N) and the [constants], e.g. a brake \"-b*phi_dot\"",
        )
        .fixed();
        speed: f64 => Key::new(
            POSITIVE,
            "m/s",
            Default::RequiredWhen("for payout_speed"),
            "payout_speed: the speed the thread is paid out at (on a spiral the bobbin turns faster as the radius shrinks); or bobbin.speed_profile",
        );
        speed_profile: Vec<[f64; 2]> => Key::new(
            ValueKind::Pairs,
            "s, m/s",
            Default::RequiredWhen("for payout_speed without bobbin.speed"),
            "payout_speed: [[t, speed], ...] from t = 0, times increasing, speeds >= 0, interpolated linearly (the paid-out length its exact integral); the last speed holds after the last time",
        )
        .fixed();
        ramp_time: f64 => Key::new(
            POSITIVE,
            "s",
            Default::RequiredWhen("for ramp"),
            "ramp: time for the rate to rise from 0 to bobbin.rate",
        );
        profile: Vec<[f64; 2]> => Key::new(
            ValueKind::Pairs,
            "s, rad/s",
            Default::RequiredWhen("for profile"),
            "profile: [[t, rate], ...] from t = 0, times increasing, rates >= 0; the last rate holds after the last time",
        )
        .fixed();
        phi: String => Key::new(
            ValueKind::Text,
            "rad",
            Default::RequiredWhen("for expression"),
            "expression: phi(t) in t and the [constants], phi(0) = 0, checked non-decreasing over the run",
        )
        .fixed();
    }
}

/// Points of the law's φ̇ sampled to check that it never reverses.
const LAW_SAMPLES: usize = 10_000;

/// The bobbin law of `bb`, checked: `φ(0) = 0`, finite, non-decreasing up to the
/// end (`end_time`, or the full deployment at `full_angle` [rad]).
pub(super) fn law(
    ck: &Checker<'_>,
    bb: &mut RawBobbin,
    constants: &[(String, Real)],
    winding: &Winding,
    full_angle: Real,
    end_time: Option<Real>,
) -> Result<BobbinLaw, ScenarioError> {
    let kind = ck.choice(&RawBobbin::law, &mut bb.law)?;
    let why = format!("bobbin.law = \"{kind}\"");
    ck.unused(
        RawBobbin::rate.path,
        bb.rate.is_some() && !matches!(kind, LawKind::Constant | LawKind::Ramp | LawKind::Dynamic),
        &why,
    )?;
    ck.unused(
        RawBobbin::speed.path,
        bb.speed.is_some() && kind != LawKind::PayoutSpeed,
        &why,
    )?;
    ck.unused(
        RawBobbin::speed_profile.path,
        bb.speed_profile.is_some() && kind != LawKind::PayoutSpeed,
        &why,
    )?;
    for (key, given) in [
        (RawBobbin::inertia.path, bb.inertia.is_some()),
        (RawBobbin::torque.path, bb.torque.is_some()),
    ] {
        ck.unused(key, given && kind != LawKind::Dynamic, &why)?;
    }
    ck.unused(
        RawBobbin::ramp_time.path,
        bb.ramp_time.is_some() && kind != LawKind::Ramp,
        &why,
    )?;
    ck.unused(
        RawBobbin::profile.path,
        bb.profile.is_some() && kind != LawKind::Profile,
        &why,
    )?;
    ck.unused(
        RawBobbin::phi.path,
        bb.phi.is_some() && kind != LawKind::Expression,
        &why,
    )?;
    match kind {
        LawKind::Constant => Ok(BobbinLaw::Constant {
            rate: ck.number(&RawBobbin::rate, &mut bb.rate)?,
        }),
        LawKind::Ramp => Ok(BobbinLaw::Ramp {
            rate: ck.number(&RawBobbin::rate, &mut bb.rate)?,
            ramp_time: ck.number(&RawBobbin::ramp_time, &mut bb.ramp_time)?,
        }),
        LawKind::Profile => Ok(BobbinLaw::Profile(profile(
            ck,
            RawBobbin::profile.path,
            &ck.required(&RawBobbin::profile, &bb.profile)?,
            "rad/s: the bobbin cannot reverse (rates must be >= 0)",
        )?)),
        LawKind::Expression => expression(
            ck,
            &ck.required(&RawBobbin::phi, &bb.phi)?,
            constants,
            full_angle,
            end_time,
        ),
        LawKind::Dynamic => {
            let inertia = ck.number(&RawBobbin::inertia, &mut bb.inertia)?;
            let initial_rate = *bb.rate.get_or_insert(0.0);
            ck.in_range(NON_NEGATIVE, RawBobbin::rate.path, initial_rate)?;
            let text = bb.torque.get_or_insert_with(|| "0".into()).clone();
            let torque = Expression::parse(&text, &TORQUE_INPUTS, constants)
                .map_err(|e| ck.fail(RawBobbin::torque.path, e))?;
            // the reel's start: at rest or at its initial rate, no tension
            // (the boundary link starts at zero length)
            let start = [0.0, 0.0, initial_rate, 0.0];
            let at_start = torque.eval(&start);
            if !at_start.is_finite() {
                return Err(ck.fail(
                    RawBobbin::torque.path,
                    format!(
                        "`{text}` is {at_start} at the start (t, phi, phi_dot, tension = {start:?})"
                    ),
                ));
            }
            Ok(BobbinLaw::Dynamic(Box::new(Reel {
                inertia,
                initial_rate,
                torque,
            })))
        }
        LawKind::PayoutSpeed => {
            let speeds = match (&bb.speed, &bb.speed_profile) {
                (Some(_), Some(_)) => {
                    return Err(ck.fail(
                        RawBobbin::speed_profile.path,
                        "is given with bobbin.speed: one or the other",
                    ));
                }
                (None, Some(points)) => profile(
                    ck,
                    RawBobbin::speed_profile.path,
                    points,
                    "m/s: the reel would have to turn backwards (speeds must be >= 0)",
                )?,
                _ => RateProfile::constant(ck.number(&RawBobbin::speed, &mut bb.speed)?),
            };
            Ok(BobbinLaw::PayoutSpeed {
                speeds,
                winding: *winding,
            })
        }
    }
}

/// The largest pitch over the core's circumference: each turn is taken as
/// a circle, and the spiral's tangent leaves it by `atan(pitch/(2π·R))`.
pub const MAX_PITCH_ANGLE: Real = 0.01;

/// `bobbin.pitch` and the winding of a thread of `length` [m] on a core of
/// `radius` [m]; the key is left out of the resolved scenario when 0 (the
/// paper's model, whose run ids it keeps).
pub(super) fn winding(
    ck: &Checker<'_>,
    bb: &mut RawBobbin,
    radius: Real,
    length: Real,
) -> Result<Winding, ScenarioError> {
    let pitch = ck.number(&RawBobbin::pitch, &mut bb.pitch)?;
    if pitch == 0.0 {
        bb.pitch = None;
    }
    let angle = pitch / (2.0 * std::f64::consts::PI * radius);
    if angle > MAX_PITCH_ANGLE {
        return Err(ck.fail(
            RawBobbin::pitch.path,
            format!(
                "{pitch:e} m a turn on a core of {radius:e} m: the spiral leaves its turns' circles \
                 by {angle:.3e} rad, over the {MAX_PITCH_ANGLE} rad the model's circular turns hold to"
            ),
        ));
    }
    Ok(Winding::new(radius, pitch, length))
}

/// The profile at `key` through `points` (`[t, value]`), checked: from
/// t = 0, times increasing, values finite and >= 0 (`negative`: the unit and
/// the reason, for a negative value).
fn profile(
    ck: &Checker<'_>,
    key: &str,
    points: &[[f64; 2]],
    negative: &str,
) -> Result<RateProfile, ScenarioError> {
    if points.is_empty() {
        return Err(ck.fail(key, "needs at least one [t, value] point"));
    }
    for (k, &[t, value]) in points.iter().enumerate() {
        let at = format!("{key}[{k}]");
        ck.in_range(NON_NEGATIVE, &at, t)?;
        if value < 0.0 || !value.is_finite() {
            return Err(ck.fail(&at, format!("{value} {negative}")));
        }
        if k == 0 && t != 0.0 {
            return Err(ck.fail(&at, format!("must start at t = 0, got {t}")));
        }
        if k > 0 && t <= points[k - 1][0] {
            return Err(ck.fail(
                &at,
                format!("times must increase, got {t} after {}", points[k - 1][0]),
            ));
        }
    }
    Ok(RateProfile::new(
        points.iter().map(|p| p[0]).collect(),
        points.iter().map(|p| p[1]).collect(),
    ))
}

/// An `"expression"` law `φ(t) = text`, checked from 0 to the end
/// (`end_time`, or the full deployment at `full_angle` [rad]): `φ(0) = 0`,
/// finite with its derivatives, never reversing.
fn expression(
    ck: &Checker<'_>,
    text: &str,
    constants: &[(String, Real)],
    full_angle: Real,
    end_time: Option<Real>,
) -> Result<BobbinLaw, ScenarioError> {
    let phi = Expression::parse(text, &["t"], constants).map_err(|e| ck.fail("bobbin.phi", e))?;
    let mut law = PhiLaw {
        phi,
        max_rate: Real::INFINITY,
    };
    let at_zero = law.at(0.0).phi;
    let starts_at_zero = at_zero.abs() <= 1e-12;
    if !starts_at_zero {
        return Err(ck.fail(
            "bobbin.phi",
            format!("`{text}` is {at_zero} at t = 0; the law starts at phi(0) = 0"),
        ));
    }
    let horizon = match end_time {
        Some(e) => e,
        None => BobbinLaw::Expression(Box::new(law.clone()))
            .time_of_angle(full_angle)
            .ok_or_else(|| {
                ck.fail(
                    "bobbin.phi",
                    format!(
                        "`{text}` never reaches full deployment ({full_angle} rad); give a run.end_time"
                    ),
                )
            })?,
    };
    let mut max_rate: Real = 0.0;
    let mut min_rate = (Real::INFINITY, 0.0);
    for k in 0..=LAW_SAMPLES {
        let t = horizon * k as Real / LAW_SAMPLES as Real;
        let BobbinKinematics {
            phi: p,
            phi_dot: v,
            phi_ddot: a,
        } = law.at(t);
        if !(p.is_finite() && v.is_finite() && a.is_finite()) {
            return Err(ck.fail(
                "bobbin.phi",
                format!("`{text}` or its derivatives are not finite at t = {t} s (phi = {p}, phi' = {v}, phi'' = {a})"),
            ));
        }
        max_rate = max_rate.max(v);
        if v < min_rate.0 {
            min_rate = (v, t);
        }
    }
    if min_rate.0 < -1e-9 * max_rate.max(Real::MIN_POSITIVE) {
        return Err(ck.fail(
            "bobbin.phi",
            format!(
                "`{text}` reverses: phi' = {} rad/s at t = {} s; the bobbin law must be non-decreasing",
                min_rate.0, min_rate.1
            ),
        ));
    }
    law.max_rate = max_rate;
    Ok(BobbinLaw::Expression(Box::new(law)))
}
