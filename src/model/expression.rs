//! User expressions (a force component, the bobbin law) parsed and checked
//! once at load with `exmex`, then evaluated from a fixed-size slot array:
//! no allocation in the right-hand side.
//!
//! Numbers may be written in scientific notation (`1e-3`, `2.5E+2`). An
//! expression is bounded in length, nesting and operators (exmex parses and
//! differentiates recursively: a sum of about 100 products, or some 40
//! nested calls, overflowed the stack), and each refusal says where.

use exmex::prelude::*;
use exmex::{Differentiate, FloatOpsFactory, MatchLiteral};

use crate::math::Real;

/// The most variables (inputs and constants) one expression may name.
const MAX_VARIABLES: usize = 32;

/// The longest expression [characters].
pub const MAX_LENGTH: usize = 1024;

/// The deepest nesting of parentheses (a call's included).
pub const MAX_DEPTH: usize = 16;

/// The most operators (`+ - * / ^`).
pub const MAX_OPERATORS: usize = 128;

/// The stack the parser and the symbolic derivative run on [bytes]: at the
/// limits above they need a few MB; this leaves room whatever thread loads.
const PARSER_STACK: usize = 64 << 20;

/// Numeric literals: digits with an optional fraction and an optional
/// exponent (`3`, `.5`, `2.`, `1e-3`, `2.5E+2`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Number;

impl MatchLiteral for Number {
    fn is_literal(text: &str) -> Option<&str> {
        let bytes = text.as_bytes();
        let digits = |from: usize| {
            bytes[from..]
                .iter()
                .take_while(|b| b.is_ascii_digit())
                .count()
        };
        let whole = digits(0);
        let mut end = whole;
        let mut fraction = 0;
        if bytes.get(end) == Some(&b'.') {
            fraction = digits(end + 1);
            end += 1 + fraction;
        }
        if whole + fraction == 0 {
            return None;
        }
        if matches!(bytes.get(end), Some(b'e' | b'E')) {
            let sign = usize::from(matches!(bytes.get(end + 1), Some(b'+' | b'-')));
            let exponent = digits(end + 1 + sign);
            if exponent > 0 {
                end += 1 + sign + exponent;
            }
        }
        Some(&text[..end])
    }
}

/// The parsed form of an expression.
type Flat = FlatEx<Real, FloatOpsFactory<Real>, Number>;

/// Runs `work` on a thread with [`PARSER_STACK`] of stack.
fn on_parser_stack<T: Send>(work: impl FnOnce() -> T + Send) -> T {
    std::thread::scope(|scope| {
        std::thread::Builder::new()
            .name("unspool-expression".into())
            .stack_size(PARSER_STACK)
            .spawn_scoped(scope, work)
            .expect("a thread for the expression parser")
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

/// Refuses what the parser should not see: characters it does not take,
/// unbalanced parentheses, and expressions past the limits, each with where.
fn check_shape(text: &str) -> Result<(), String> {
    let length = text.chars().count();
    if length > MAX_LENGTH {
        return Err(format!(
            "`{}…` is {length} characters long; at most {MAX_LENGTH}",
            text.chars().take(40).collect::<String>()
        ));
    }
    if text.trim().is_empty() {
        return Err("is empty: give an expression, e.g. `0`".into());
    }
    let (mut depth, mut deepest, mut operators) = (0usize, 0usize, 0usize);
    let mut open = Vec::new();
    for (k, c) in text.chars().enumerate() {
        let at = |what: &str| format!("`{text}`: {what} at character {} (`{c}`)", k + 1);
        match c {
            '(' => {
                open.push(k);
                depth += 1;
                deepest = deepest.max(depth);
            }
            ')' => {
                if depth == 0 {
                    return Err(at("a closing parenthesis without its opening one"));
                }
                open.pop();
                depth -= 1;
            }
            '+' | '-' | '*' | '/' | '^' => operators += 1,
            c if c.is_alphanumeric() || c == '_' || c == '.' || c == ',' || c.is_whitespace() => {}
            _ => return Err(at("a character an expression cannot hold")),
        }
    }
    if let Some(&k) = open.last() {
        return Err(format!(
            "`{text}`: the parenthesis at character {} is never closed",
            k + 1
        ));
    }
    if deepest > MAX_DEPTH {
        return Err(format!(
            "`{text}` nests parentheses {deepest} deep; at most {MAX_DEPTH}"
        ));
    }
    if operators > MAX_OPERATORS {
        return Err(format!(
            "`{text}` has {operators} operators; at most {MAX_OPERATORS}"
        ));
    }
    Ok(())
}

/// An expression parsed and checked at load: its variables mapped, in
/// `exmex`'s (alphabetical) order, to an input slot or a constant.
#[derive(Debug, Clone)]
pub struct Expression {
    text: String,
    flat: Flat,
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
        check_shape(text)?;
        let flat = on_parser_stack(|| Flat::parse(text))
            .map_err(|e| format!("`{text}` cannot be read as an expression ({e})"))?;
        Expression::from_flat(text, flat, inputs, constants)
    }

    fn from_flat(
        text: &str,
        flat: Flat,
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
        let flat = on_parser_stack(|| self.flat.clone().partial(index))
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
