//! What a scenario adds to the bare model (issue 7): distributed external
//! forces on the descended thread, and user expressions (forces, the bobbin
//! law) parsed and checked once at load with `exmex`.
//!
//! The force terms are a short list composed once per run; the right-hand
//! side walks the list once per call, each term a tight loop over the nodes,
//! so a scene without a term pays nothing for it.

use exmex::Differentiate;
use exmex::prelude::*;

use crate::math::{Real, Vec3};

/// The variables an expression of a force may use, in this order.
pub const FORCE_INPUTS: [&str; 7] = ["x", "y", "z", "vx", "vy", "vz", "t"];

/// The solar radiation pressure at 1 AU [N/m²]: the solar constant
/// 1361 W/m² over the speed of light (McInnes, *Solar Sailing*, 1999, §2.3.2).
pub const SOLAR_PRESSURE_1AU: Real = 1361.0 / 299_792_458.0;

/// The most variables (inputs and constants) one expression may name.
const MAX_VARIABLES: usize = 32;

/// An expression parsed and checked at load: its variables mapped, in
/// `exmex`'s (alphabetical) order, to an input slot or a constant.
#[derive(Debug, Clone)]
pub struct Expression {
    text: String,
    flat: FlatEx<Real>,
    sources: Vec<Source>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    Input(usize),
    Constant(Real),
}

impl PartialEq for Expression {
    fn eq(&self, other: &Expression) -> bool {
        self.text == other.text && self.sources == other.sources
    }
}

impl Expression {
    /// Parses `text`, whose names are `inputs` or the keys of `constants`;
    /// an unknown name or a syntax error is an error message.
    pub fn parse(
        text: &str,
        inputs: &[&str],
        constants: &[(String, Real)],
    ) -> Result<Expression, String> {
        let flat = FlatEx::<Real>::parse(text).map_err(|e| format!("`{text}`: {e}"))?;
        Expression::from_flat(text, flat, inputs, constants)
    }

    fn from_flat(
        text: &str,
        flat: FlatEx<Real>,
        inputs: &[&str],
        constants: &[(String, Real)],
    ) -> Result<Expression, String> {
        let sources = flat
            .var_names()
            .iter()
            .map(|name| {
                if let Some(k) = inputs.iter().position(|i| i == name) {
                    Ok(Source::Input(k))
                } else if let Some((_, v)) = constants.iter().find(|(c, _)| c == name) {
                    Ok(Source::Constant(*v))
                } else {
                    Err(format!(
                        "`{text}`: unknown name `{name}` (known: {}{})",
                        inputs.join(", "),
                        constants
                            .iter()
                            .map(|(c, _)| format!(", {c}"))
                            .collect::<String>()
                    ))
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        if sources.len() > MAX_VARIABLES {
            return Err(format!(
                "`{text}` names {} variables; at most {MAX_VARIABLES}",
                sources.len()
            ));
        }
        Ok(Expression {
            text: text.to_string(),
            flat,
            sources,
        })
    }

    /// Whether the expression depends on no input (only on constants).
    pub fn names_no_input(&self) -> bool {
        self.sources
            .iter()
            .all(|s| matches!(s, Source::Constant(_)))
    }

    /// The text as given.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The value at `inputs` (in the order given to [`parse`](Self::parse));
    /// NaN where the expression cannot be evaluated.
    #[inline]
    pub fn eval(&self, inputs: &[Real]) -> Real {
        let mut values = [0.0; MAX_VARIABLES];
        for (value, source) in values.iter_mut().zip(&self.sources) {
            *value = match *source {
                Source::Input(k) => inputs[k],
                Source::Constant(c) => c,
            };
        }
        self.flat
            .eval(&values[..self.sources.len()])
            .unwrap_or(Real::NAN)
    }

    /// The symbolic partial derivative (by `exmex`) with respect to input
    /// `input` (0 if the expression does not name it).
    pub fn derivative(&self, input: usize, inputs: &[&str]) -> Result<Expression, String> {
        let Some(index) = self.sources.iter().position(|s| *s == Source::Input(input)) else {
            return Expression::parse("0", inputs, &[]);
        };
        let flat = self
            .flat
            .clone()
            .partial(index)
            .map_err(|e| format!("`{}`: no derivative: {e}", self.text))?;
        let constants: Vec<(String, Real)> = self
            .flat
            .var_names()
            .iter()
            .zip(&self.sources)
            .filter_map(|(name, s)| match s {
                Source::Constant(c) => Some((name.clone(), *c)),
                Source::Input(_) => None,
            })
            .collect();
        let text = format!("d({})/d{}", self.text, inputs[input]);
        Expression::from_flat(&text, flat, inputs, &constants)
    }
}

/// One distributed force term on the descended nodes (MODEL.md §5: the
/// resultant over the node's length of thread, `l0`, or `l0/2` at the tip
/// and at a released root; per mass for inertial fields).
#[derive(Debug, Clone, PartialEq)]
pub enum Force {
    /// A constant force per length [N/m].
    Uniform { per_length: Vec3 },
    /// A uniform field [m/s²]: `m_i·g` on every descended node (tip mass included).
    Gravity { acceleration: Vec3 },
    /// Sunlight on a flat blade of `width` [m] (see [`solar_pressure_per_area`]),
    /// its width along the bobbin axis Y made perpendicular to the local tangent.
    SolarPressure {
        width: Real,
        reflectivity: Real,
        /// Unit vector towards the sun in the bobbin (body) frame.
        sun: Vec3,
        /// Radiation pressure [N/m²].
        pressure: Real,
    },
    /// A resisting medium at rest in the frame: `−k·v` per length,
    /// `coefficient` `k` [N·s/m²].
    LinearDrag { coefficient: Real },
    /// `(fx, fy, fz)` [N/m] of `x, y, z, vx, vy, vz, t` and the constants.
    Expression(Box<[Component; 3]>),
}

/// One component of an expression force: folded to its value at load when it
/// names no input (a constant costs no evaluation in the loop).
#[derive(Debug, Clone, PartialEq)]
pub enum Component {
    Constant(Real),
    Varying(Box<Expression>),
}

impl Component {
    /// The component of `expression`.
    pub fn of(expression: Expression) -> Component {
        if expression.names_no_input() {
            Component::Constant(expression.eval(&[]))
        } else {
            Component::Varying(Box::new(expression))
        }
    }

    #[inline]
    fn eval(&self, inputs: &[Real]) -> Real {
        match self {
            Component::Constant(v) => *v,
            Component::Varying(e) => e.eval(inputs),
        }
    }
}

/// The force per area [N/m²] of sunlight on a flat plate with unit normal
/// `normal`, towards-the-sun unit vector `sun`, pressure `p` and specular
/// reflectivity `ρ` (the rest absorbed): with `cos θ = |n·s|` and `n'` the
/// normal on the side away from the sun,
/// `f = p·cos θ·[(1 − ρ)·(−s) + 2ρ·cos θ·n']`
/// (McInnes, *Solar Sailing*, 1999, eqs. 2.21–2.23, without diffuse
/// reflection or emission). For `ρ = 1` it is along the normal,
/// `2p·cos²θ·n'`; facing the sun, `p·(1 + ρ)` away from it.
#[inline]
pub fn solar_pressure_per_area(
    normal: &Vec3,
    sun: &Vec3,
    pressure: Real,
    reflectivity: Real,
) -> Vec3 {
    let along = normal.dot(sun);
    let cos_theta = along.abs();
    let away = if along > 0.0 { -normal } else { *normal };
    (-sun * (1.0 - reflectivity) + away * (2.0 * reflectivity * cos_theta)) * (pressure * cos_theta)
}

/// Adds the external forces [N] of `forces` at time `t` to `out[i]` for the
/// descended nodes `0..descended`. `share[i]` is node `i`'s length of thread
/// [m], `mass[i]` its mass; `anchor` is the far end of the boundary link (for
/// the local tangent of the boundary node), `None` when the thread is released.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn add_external_forces(
    forces: &[Force],
    t: Real,
    descended: usize,
    pos: &[Vec3],
    vel: &[Vec3],
    share: &[Real],
    mass: &[Real],
    anchor: Option<Vec3>,
    out: &mut [Vec3],
) {
    for force in forces {
        match force {
            Force::Uniform { per_length } => {
                for i in 0..descended {
                    out[i] += per_length * share[i];
                }
            }
            Force::Gravity { acceleration } => {
                for i in 0..descended {
                    out[i] += acceleration * mass[i];
                }
            }
            Force::LinearDrag { coefficient } => {
                for i in 0..descended {
                    out[i] -= vel[i] * (coefficient * share[i]);
                }
            }
            Force::SolarPressure {
                width,
                reflectivity,
                sun,
                pressure,
            } => {
                for i in 0..descended {
                    // The blade leaves the bobbin with its width along the
                    // bobbin axis Y and is taken untwisted: its width is Y
                    // made perpendicular to the local tangent, its normal the
                    // tangent × that width.
                    let behind = if i > 0 { pos[i - 1] } else { pos[i] };
                    let ahead = if i + 1 < descended {
                        pos[i + 1]
                    } else {
                        anchor.unwrap_or(pos[i])
                    };
                    let Some(tangent) = (behind - ahead).try_normalize(0.0) else {
                        continue;
                    };
                    let across = Vec3::y() - tangent * tangent.y;
                    if let Some(normal) = tangent.cross(&across).try_normalize(1e-12) {
                        let f = solar_pressure_per_area(&normal, sun, *pressure, *reflectivity);
                        out[i] += f * (width * share[i]);
                    }
                }
            }
            Force::Expression(f) => {
                for i in 0..descended {
                    let (p, v) = (pos[i], vel[i]);
                    let inputs = [p.x, p.y, p.z, v.x, v.y, v.z, t];
                    out[i] += Vec3::new(f[0].eval(&inputs), f[1].eval(&inputs), f[2].eval(&inputs))
                        * share[i];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expressions_map_names_to_inputs_and_constants() {
        let c = vec![("k".to_string(), 2.0)];
        let e = Expression::parse("k*x + t^2", &FORCE_INPUTS, &c).unwrap();
        assert_eq!(e.eval(&[3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0]), 22.0);
        let d = e.derivative(6, &FORCE_INPUTS).unwrap();
        assert!((d.eval(&[3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0]) - 8.0).abs() < 1e-12);
        let err = Expression::parse("k*w", &FORCE_INPUTS, &c).unwrap_err();
        assert!(err.contains("unknown name `w`"), "{err}");
        assert!(Expression::parse("x*(", &FORCE_INPUTS, &c).is_err());
    }

    #[test]
    fn a_blade_facing_the_sun_feels_p_times_one_plus_rho() {
        let sun = Vec3::new(0.0, 0.0, 1.0);
        for rho in [0.0, 0.5, 1.0] {
            let f = solar_pressure_per_area(&Vec3::new(0.0, 0.0, -1.0), &sun, 2.0, rho);
            assert!((f - Vec3::new(0.0, 0.0, -2.0 * (1.0 + rho))).norm() < 1e-15);
        }
        // edge-on: nothing; at 60° with ρ = 1: 2p·cos²θ along the normal
        let edge = solar_pressure_per_area(&Vec3::new(1.0, 0.0, 0.0), &sun, 2.0, 1.0);
        assert!(edge.norm() < 1e-15);
        let n = Vec3::new(3f64.sqrt() / 2.0, 0.0, 0.5);
        let f = solar_pressure_per_area(&n, &sun, 2.0, 1.0);
        assert!((f + n * (2.0 * 2.0 * 0.25)).norm() < 1e-15);
    }
}
