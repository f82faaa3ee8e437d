//! User expressions (a force component, the bobbin law) parsed and checked
//! once at load with `exmex`, then evaluated from a fixed-size slot array:
//! no allocation in the right-hand side. An expression is evaluated on
//! numbers, or on jets ([`Jet`]) for its derivatives along one input.
//!
//! Numbers may be written in scientific notation (`1e-3`, `2.5E+2`). An
//! expression is bounded in length, nesting and operators (exmex parses
//! recursively), and each refusal says where: within the bounds, parsing
//! takes under 256 KB of stack, which any thread has.

use exmex::prelude::*;
use exmex::{FloatOpsFactory, MakeOperators, MatchLiteral};

use crate::math::Real;
use crate::model::jet::{Jet, JetOps};

/// The most variables (inputs and constants) one expression may name.
const MAX_VARIABLES: usize = 32;

/// The longest expression [characters].
pub const MAX_LENGTH: usize = 1024;

/// The deepest nesting of parentheses (a call's included).
pub const MAX_DEPTH: usize = 16;

/// The most operators (`+ - * / ^`).
pub const MAX_OPERATORS: usize = 128;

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

/// What an expression is evaluated on: numbers, or jets.
pub trait Value:
    Copy + Default + PartialEq + std::fmt::Debug + std::str::FromStr<Err: std::fmt::Debug>
{
    /// The operators (the same names on every kind).
    type Ops: MakeOperators<Self>;
    /// A constant of the scenario as a value.
    fn constant(c: Real) -> Self;
}

impl Value for Real {
    type Ops = FloatOpsFactory<Real>;
    fn constant(c: Real) -> Real {
        c
    }
}

impl Value for Jet {
    type Ops = JetOps;
    fn constant(c: Real) -> Jet {
        Jet::constant(c)
    }
}

/// The parsed form of an expression.
type Flat<T> = FlatEx<T, <T as Value>::Ops, Number>;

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
pub struct Expression<T: Value = Real> {
    text: String,
    flat: Flat<T>,
    sources: Vec<Source>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Source {
    Input(usize),
    Constant(Real),
}

impl<T: Value> PartialEq for Expression<T> {
    fn eq(&self, other: &Expression<T>) -> bool {
        self.text == other.text && self.sources == other.sources
    }
}

impl<T: Value> Expression<T> {
    /// Parses `text`, whose names are `inputs` or the keys of `constants`;
    /// an unknown name or a syntax error is an error message.
    pub fn parse(
        text: &str,
        inputs: &[&str],
        constants: &[(String, Real)],
    ) -> Result<Expression<T>, String> {
        check_shape(text)?;
        let flat = Flat::<T>::parse(text)
            .map_err(|e| format!("`{text}` cannot be read as an expression ({e})"))?;
        Expression::from_flat(text, flat, inputs, constants)
    }

    fn from_flat(
        text: &str,
        flat: Flat<T>,
        inputs: &[&str],
        constants: &[(String, Real)],
    ) -> Result<Expression<T>, String> {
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
    pub fn eval(&self, inputs: &[T]) -> T {
        let mut values = [T::default(); MAX_VARIABLES];
        for (value, source) in values.iter_mut().zip(&self.sources) {
            *value = match *source {
                Source::Input(k) => inputs[k],
                Source::Constant(c) => T::constant(c),
            };
        }
        self.flat
            .eval(&values[..self.sources.len()])
            .unwrap_or(T::constant(Real::NAN))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::forces::FORCE_INPUTS;

    #[test]
    fn expressions_map_names_to_inputs_and_constants() {
        let c = vec![("k".to_string(), 2.0)];
        let e = Expression::<Real>::parse("k*x + t^2", &FORCE_INPUTS, &c).unwrap();
        assert_eq!(e.eval(&[3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0]), 22.0);
        // on jets along t: d/dt (k*x + t^2) = 2t, d2/dt2 = 2
        let e = Expression::<Jet>::parse("k*x + t^2", &FORCE_INPUTS, &c).unwrap();
        let mut inputs = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0].map(Jet::constant);
        inputs[6] = Jet::variable(4.0);
        assert_eq!(
            e.eval(&inputs),
            Jet {
                value: 22.0,
                first: 8.0,
                second: 2.0
            }
        );
        let err = Expression::<Real>::parse("k*w", &FORCE_INPUTS, &c).unwrap_err();
        assert!(err.contains("unknown name `w`"), "{err}");
        assert!(Expression::<Real>::parse("x*(", &FORCE_INPUTS, &c).is_err());
    }

    #[test]
    fn expressions_at_the_limits_parse_and_evaluate_on_a_small_stack() {
        // exmex recurses on nesting and on chains of operators: at the
        // limits it needs under 256 KB (measured: 128 KB overflow, 256 KB
        // hold), a quarter of a spawned thread's default 2 MB
        let texts = [
            format!("{}t{}", "sin(".repeat(MAX_DEPTH), ")".repeat(MAX_DEPTH)),
            vec!["t*t"; MAX_OPERATORS / 3].join("+"),
            vec!["t"; MAX_OPERATORS + 1].join("^"),
            format!("{}t", "-".repeat(MAX_OPERATORS)),
            format!("{}t{}", "(t+".repeat(MAX_DEPTH), ")".repeat(MAX_DEPTH)),
            format!(
                "{}t{}",
                "(".repeat(MAX_DEPTH),
                "*t-t/t+t^t)".repeat(MAX_DEPTH)
            ),
        ];
        std::thread::Builder::new()
            .stack_size(512 << 10)
            .spawn(move || {
                for text in &texts {
                    let e = Expression::<Jet>::parse(text, &["t"], &[]).unwrap();
                    assert!(e.eval(&[Jet::variable(0.3)]).value.is_finite(), "{text}");
                    let e = Expression::<Real>::parse(text, &["t"], &[]).unwrap();
                    assert!(e.eval(&[0.3]).is_finite(), "{text}");
                }
            })
            .unwrap()
            .join()
            .unwrap();
    }
}
