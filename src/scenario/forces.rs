//! `[[forces]]` (the distributed forces on the descended thread, MODEL.md §5)
//! and `[constants]` (named numbers their expressions may use).

use std::collections::BTreeMap;

use super::keys::{
    ANY, CONSTANT_PATH, Default, FRACTION, Key, NON_NEGATIVE, POSITIVE, ValueKind, choice,
    scenario_table,
};
use super::{Checker, ScenarioError};
use crate::math::{Real, Vec3};
use crate::model::expression::Expression;
use crate::model::forces::{
    Component, FORCE_INPUTS, Force, ForceKind, SOLAR_PRESSURE_1AU, states_a_run_passes,
};
use crate::model::{Model, TORQUE_INPUTS};

scenario_table! {
    /// One `[[forces]]` entry; which fields apply depends on `kind`.
    RawForce = "forces[]" {
        kind: ForceKind => Key::new(
            choice::<ForceKind>(),
            "-",
            Default::Required,
            "[[forces]]: one distributed force on the free and boundary nodes (never on the bobbin), per node over its length of thread (l0; l0/2 at the tip)",
        )
        .fixed();
        force: [f64; 3] => Key::new(ValueKind::Vector, "N/m", Default::RequiredWhen("for uniform"), "uniform: the force per length").fixed();
        acceleration: [f64; 3] => Key::new(
            ValueKind::Vector,
            "m/s^2",
            Default::RequiredWhen("for gravity"),
            "gravity: the field; m_i*g on each node (tip mass included)",
        )
        .fixed();
        width: f64 => Key::new(
            POSITIVE,
            "m",
            Default::RequiredWhen("for solar_pressure"),
            "solar_pressure: blade width (along the bobbin axis Y)",
        )
        .fixed();
        reflectivity: f64 => Key::new(
            FRACTION,
            "1",
            Default::Number(1.0),
            "solar_pressure: specular reflectivity rho from 0 to 1, the rest absorbed",
        )
        .fixed();
        sun: [f64; 3] => Key::new(
            ValueKind::Vector,
            "-",
            Default::RequiredWhen("for solar_pressure"),
            "solar_pressure: direction towards the sun in the bobbin (body) frame",
        )
        .fixed();
        pressure: f64 => Key::new(
            POSITIVE,
            "N/m^2",
            Default::Number(SOLAR_PRESSURE_1AU),
            "solar_pressure: radiation pressure (solar constant / c; the default is at 1 AU)",
        )
        .fixed();
        coefficient: f64 => Key::new(
            NON_NEGATIVE,
            "N*s/m^2",
            Default::RequiredWhen("for linear_drag"),
            "linear_drag: k in -k*v per length (a medium at rest in the frame)",
        )
        .fixed();
        fx: String => Key::new(
            ValueKind::Text,
            "N/m",
            Default::Text("0"),
            "expression: fx of x, y, z, vx, vy, vz, t and the [constants]",
        )
        .fixed();
        fy: String => Key::new(ValueKind::Text, "N/m", Default::Text("0"), "expression: fy").fixed();
        fz: String => Key::new(ValueKind::Text, "N/m", Default::Text("0"), "expression: fz").fixed();
    }
}

/// The key of every `[constants]` entry.
pub(super) const CONSTANT: Key = Key {
    path: CONSTANT_PATH,
    ..Key::new(
        ANY,
        "-",
        Default::Derived("none"),
        "[constants]: a named number the expressions may use (any name)",
    )
    .no_column()
};

/// `[constants]`, each finite (an empty table is resolved as none).
pub(super) fn constants(
    ck: &Checker<'_>,
    raw: &mut Option<BTreeMap<String, f64>>,
) -> Result<Vec<(String, Real)>, ScenarioError> {
    let constants = raw
        .iter()
        .flatten()
        .map(|(name, &value)| {
            let key = format!("constants.{name}");
            if FORCE_INPUTS.contains(&name.as_str()) || TORQUE_INPUTS.contains(&name.as_str()) {
                return Err(ck.fail(
                    &key,
                    format!(
                        "`{name}` is the name of an input of the expressions ({}; a reel's torque: {}): a constant cannot take it",
                        FORCE_INPUTS.join(", "),
                        TORQUE_INPUTS.join(", ")
                    ),
                ));
            }
            Ok((name.clone(), ck.in_range(CONSTANT.kind, &key, value)?))
        })
        .collect::<Result<Vec<_>, ScenarioError>>()?;
    if constants.is_empty() {
        *raw = None;
    }
    Ok(constants)
}

/// A vector field of a `[[forces]]` entry, finite.
fn finite_vector(ck: &Checker<'_>, path: &str, v: [f64; 3]) -> Result<Vec3, ScenarioError> {
    for x in v {
        ck.in_range(ANY, path, x)?;
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

/// The fields each kind uses.
fn uses(kind: ForceKind, field: &Key) -> bool {
    let leaf = field.leaf();
    match kind {
        ForceKind::Uniform => leaf == "force",
        ForceKind::Gravity => leaf == "acceleration",
        ForceKind::SolarPressure => ["width", "reflectivity", "sun", "pressure"].contains(&leaf),
        ForceKind::LinearDrag => leaf == "coefficient",
        ForceKind::Expression => ["fx", "fy", "fz"].contains(&leaf),
    }
}

/// The `[[forces]]` entries, checked, with their defaults filled in (an
/// empty list is resolved as none). Expressions are evaluated at two states
/// the run passes through (the tip at `Q` at t = 0, and the free-unwinding
/// line at half the run) and refused if not finite there.
pub(super) fn validate(
    ck: &Checker<'_>,
    raw: &mut Option<Vec<RawForce>>,
    constants: &[(String, Real)],
    model: &Model,
    end_time: Option<Real>,
) -> Result<Vec<Force>, ScenarioError> {
    let mut forces = Vec::new();
    for (k, entry) in raw.iter_mut().flatten().enumerate() {
        let path = |field: &Key| format!("forces[{k}].{}", field.leaf());
        let kind = ck
            .required(&RawForce::kind, &entry.kind)
            .map_err(|_| ck.fail(&path(&RawForce::kind), "is required"))?;
        let given = [
            (&RawForce::force, entry.force.is_some()),
            (&RawForce::acceleration, entry.acceleration.is_some()),
            (&RawForce::width, entry.width.is_some()),
            (&RawForce::reflectivity, entry.reflectivity.is_some()),
            (&RawForce::sun, entry.sun.is_some()),
            (&RawForce::pressure, entry.pressure.is_some()),
            (&RawForce::coefficient, entry.coefficient.is_some()),
            (&RawForce::fx, entry.fx.is_some()),
            (&RawForce::fy, entry.fy.is_some()),
            (&RawForce::fz, entry.fz.is_some()),
        ];
        for (field, present) in given {
            ck.unused(
                &path(field),
                present && !uses(kind, field),
                &format!("a force of kind {kind:?}"),
            )?;
        }
        let vector = |field: &Key, value: Option<[f64; 3]>| {
            let v = value.ok_or_else(|| ck.fail(&path(field), "is required"))?;
            finite_vector(ck, &path(field), v)
        };
        let force = match kind {
            ForceKind::Uniform => Force::Uniform {
                per_length: vector(&RawForce::force, entry.force)?,
            },
            ForceKind::Gravity => Force::Gravity {
                acceleration: vector(&RawForce::acceleration, entry.acceleration)?,
            },
            ForceKind::LinearDrag => Force::LinearDrag {
                coefficient: ck.number_at(
                    &RawForce::coefficient,
                    &path(&RawForce::coefficient),
                    &mut entry.coefficient,
                )?,
            },
            ForceKind::SolarPressure => {
                let width =
                    ck.number_at(&RawForce::width, &path(&RawForce::width), &mut entry.width)?;
                let reflectivity = ck.number_at(
                    &RawForce::reflectivity,
                    &path(&RawForce::reflectivity),
                    &mut entry.reflectivity,
                )?;
                let sun = vector(&RawForce::sun, entry.sun)?;
                if sun.norm() == 0.0 {
                    return Err(
                        ck.fail(&path(&RawForce::sun), "must be a direction, got [0, 0, 0]")
                    );
                }
                let pressure = ck.number_at(
                    &RawForce::pressure,
                    &path(&RawForce::pressure),
                    &mut entry.pressure,
                )?;
                Force::SolarPressure {
                    width,
                    reflectivity,
                    sun: sun.normalize(),
                    pressure,
                }
            }
            ForceKind::Expression => {
                let parts = [
                    (&RawForce::fx, &mut entry.fx),
                    (&RawForce::fy, &mut entry.fy),
                    (&RawForce::fz, &mut entry.fz),
                ];
                let mut parsed = Vec::new();
                for (field, text) in parts {
                    let text = text.get_or_insert_with(|| "0".into()).clone();
                    let e = Expression::parse(&text, &FORCE_INPUTS, constants)
                        .map_err(|e| ck.fail(&path(field), e))?;
                    for (label, inputs) in states_a_run_passes(model, end_time) {
                        let v = e.eval(&inputs);
                        if !v.is_finite() {
                            return Err(ck.fail(
                                &path(field),
                                format!("`{text}` is {v} at {label} (x, y, z, vx, vy, vz, t = {inputs:?})"),
                            ));
                        }
                    }
                    parsed.push(e);
                }
                let [fx, fy, fz]: [Expression; 3] = parsed.try_into().expect("three components");
                Force::Expression(Box::new([fx, fy, fz].map(Component::of)))
            }
        };
        forces.push(force);
    }
    if forces.is_empty() {
        *raw = None;
    }
    Ok(forces)
}
