//! User expressions (a force component, the bobbin law) parsed and checked
//! once at load with `exmex`, then evaluated from a fixed-size slot array:
//! no allocation in the right-hand side.

use exmex::Differentiate;
use exmex::prelude::*;

use crate::math::Real;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::forces::FORCE_INPUTS;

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
}
