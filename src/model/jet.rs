//! Second-order jets: a value with its first and second derivatives along
//! one variable, carried through an expression's evaluation (forward-mode
//! automatic differentiation). `φ̇` and `φ̈` of a `bobbin.phi` expression
//! come from one evaluation of `φ` on jets, at about three times its cost
//! whatever its shape, where a symbolic second derivative grows with the
//! cube of a product's factors (126 factors took over 5.8 GB).

use std::ops::{Add, Div, Mul, Neg, Sub};
use std::str::FromStr;

use exmex::{BinOp, MakeOperators, Operator};

use crate::math::Real;

/// `f(x)`, `f′(x)` and `f″(x)` of one variable `x`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Jet {
    pub value: Real,
    pub first: Real,
    pub second: Real,
}

impl Jet {
    /// A constant: its derivatives are zero.
    pub const fn constant(value: Real) -> Jet {
        Jet {
            value,
            first: 0.0,
            second: 0.0,
        }
    }

    /// The variable itself at `value`: `x′ = 1`, `x″ = 0`.
    pub const fn variable(value: Real) -> Jet {
        Jet {
            value,
            first: 1.0,
            second: 0.0,
        }
    }

    /// `f(self)` by the chain rule, from `f` and its derivatives at the value.
    fn chain(self, (f, df, ddf): (Real, Real, Real)) -> Jet {
        Jet {
            value: f,
            first: df * self.first,
            second: ddf * self.first * self.first + df * self.second,
        }
    }

    /// A function whose derivatives vanish where it is defined (a step).
    fn step(self, f: fn(Real) -> Real) -> Jet {
        Jet::constant(f(self.value))
    }

    fn powf(self, exponent: Jet) -> Jet {
        if exponent.first == 0.0 && exponent.second == 0.0 {
            let (u, p) = (self.value, exponent.value);
            // (p − 1)·u^(p−2) is 0 for p = 1 even at u = 0, where 0·∞ is NaN
            let ddf = if p == 1.0 {
                0.0
            } else {
                p * (p - 1.0) * u.powf(p - 2.0)
            };
            return self.chain((u.powf(p), p * u.powf(p - 1.0), ddf));
        }
        (exponent * self.ln()).exp()
    }

    fn atan2(self, x: Jet) -> Jet {
        let y = self;
        let r2 = x.value * x.value + y.value * y.value;
        let n = x.value * y.first - y.value * x.first;
        let dn = x.value * y.second - y.value * x.second;
        let dr2 = 2.0 * (x.value * x.first + y.value * y.first);
        Jet {
            value: y.value.atan2(x.value),
            first: n / r2,
            second: (dn * r2 - n * dr2) / (r2 * r2),
        }
    }

    fn sin(self) -> Jet {
        let (s, c) = self.value.sin_cos();
        self.chain((s, c, -s))
    }

    fn cos(self) -> Jet {
        let (s, c) = self.value.sin_cos();
        self.chain((c, -s, -c))
    }

    fn tan(self) -> Jet {
        let t = self.value.tan();
        let d = 1.0 + t * t;
        self.chain((t, d, 2.0 * t * d))
    }

    fn asin(self) -> Jet {
        let u = self.value;
        let w = 1.0 - u * u;
        self.chain((u.asin(), 1.0 / w.sqrt(), u / (w * w.sqrt())))
    }

    fn acos(self) -> Jet {
        let u = self.value;
        let w = 1.0 - u * u;
        self.chain((u.acos(), -1.0 / w.sqrt(), -u / (w * w.sqrt())))
    }

    fn atan(self) -> Jet {
        let u = self.value;
        let w = 1.0 + u * u;
        self.chain((u.atan(), 1.0 / w, -2.0 * u / (w * w)))
    }

    fn sinh(self) -> Jet {
        let u = self.value;
        self.chain((u.sinh(), u.cosh(), u.sinh()))
    }

    fn cosh(self) -> Jet {
        let u = self.value;
        self.chain((u.cosh(), u.sinh(), u.cosh()))
    }

    fn tanh(self) -> Jet {
        let t = self.value.tanh();
        let d = 1.0 - t * t;
        self.chain((t, d, -2.0 * t * d))
    }

    fn asinh(self) -> Jet {
        let u = self.value;
        let w = u * u + 1.0;
        self.chain((u.asinh(), 1.0 / w.sqrt(), -u / (w * w.sqrt())))
    }

    fn acosh(self) -> Jet {
        let u = self.value;
        let w = u * u - 1.0;
        self.chain((u.acosh(), 1.0 / w.sqrt(), -u / (w * w.sqrt())))
    }

    fn atanh(self) -> Jet {
        let u = self.value;
        let w = 1.0 - u * u;
        self.chain((u.atanh(), 1.0 / w, 2.0 * u / (w * w)))
    }

    fn exp(self) -> Jet {
        let e = self.value.exp();
        self.chain((e, e, e))
    }

    fn sqrt(self) -> Jet {
        let s = self.value.sqrt();
        self.chain((s, 0.5 / s, -0.25 / (s * s * s)))
    }

    fn cbrt(self) -> Jet {
        let c = self.value.cbrt();
        self.chain((c, 1.0 / (3.0 * c * c), -2.0 / (9.0 * c.powi(5))))
    }

    /// `ln(u)/ln(base)` (`base_ln` = ln(base)).
    fn log(self, base_ln: Real) -> Jet {
        let u = self.value;
        self.chain((
            u.ln() / base_ln,
            1.0 / (u * base_ln),
            -1.0 / (u * u * base_ln),
        ))
    }

    fn ln(self) -> Jet {
        self.log(1.0)
    }

    fn abs(self) -> Jet {
        let sign = self.value.signum();
        Jet {
            value: self.value.abs(),
            first: sign * self.first,
            second: sign * self.second,
        }
    }

    fn fract(self) -> Jet {
        Jet {
            value: self.value.fract(),
            ..self
        }
    }

    /// The jet of the smaller (`smaller`) or the larger value.
    fn pick(self, other: Jet, smaller: bool) -> Jet {
        if (self.value <= other.value) == smaller {
            self
        } else {
            other
        }
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(self, b: Jet) -> Jet {
        Jet {
            value: self.value + b.value,
            first: self.first + b.first,
            second: self.second + b.second,
        }
    }
}

impl Sub for Jet {
    type Output = Jet;
    fn sub(self, b: Jet) -> Jet {
        self + (-b)
    }
}

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        Jet {
            value: -self.value,
            first: -self.first,
            second: -self.second,
        }
    }
}

impl Mul for Jet {
    type Output = Jet;
    fn mul(self, b: Jet) -> Jet {
        let a = self;
        Jet {
            value: a.value * b.value,
            first: a.first * b.value + a.value * b.first,
            // 2·(a′·b′), not (2·a′)·b′: a first derivative near f64's largest
            // doubled would overflow against a zero b′ (1e308·t·1e-308)
            second: a.second * b.value + 2.0 * (a.first * b.first) + a.value * b.second,
        }
    }
}

impl Div for Jet {
    type Output = Jet;
    fn div(self, b: Jet) -> Jet {
        let a = self;
        let q = a.value / b.value;
        let q1 = (a.first - q * b.first) / b.value;
        Jet {
            value: q,
            first: q1,
            second: (a.second - 2.0 * (q1 * b.first) - q * b.second) / b.value,
        }
    }
}

/// A literal is a constant.
impl FromStr for Jet {
    type Err = std::num::ParseFloatError;
    fn from_str(text: &str) -> Result<Jet, Self::Err> {
        text.parse().map(Jet::constant)
    }
}

/// The operators of `exmex`'s `FloatOpsFactory`, on jets: the same names,
/// priorities and constants, so that a text means on jets what it means on
/// numbers.
#[derive(Debug, Clone, Copy)]
pub struct JetOps;

impl MakeOperators<Jet> for JetOps {
    fn make<'a>() -> Vec<Operator<'a, Jet>> {
        let bin = |apply: fn(Jet, Jet) -> Jet, prio: i64, is_commutative: bool| BinOp {
            apply,
            prio,
            is_commutative,
        };
        use std::f64::consts::{E, LN_2, LN_10, PI, TAU};
        vec![
            Operator::make_bin("^", bin(Jet::powf, 4, false)),
            Operator::make_bin("*", bin(|a, b| a * b, 2, true)),
            Operator::make_bin("/", bin(|a, b| a / b, 3, false)),
            Operator::make_bin_unary("+", bin(|a, b| a + b, 0, true), |a| a),
            Operator::make_bin_unary("-", bin(|a, b| a - b, 1, false), |a| -a),
            Operator::make_bin("atan2", bin(Jet::atan2, 0, false)),
            Operator::make_bin("min", bin(|a, b| a.pick(b, true), 0, false)),
            Operator::make_bin("max", bin(|a, b| a.pick(b, false), 0, false)),
            Operator::make_unary("abs", Jet::abs),
            Operator::make_unary("signum", |a| a.step(Real::signum)),
            Operator::make_unary("sin", Jet::sin),
            Operator::make_unary("cos", Jet::cos),
            Operator::make_unary("tan", Jet::tan),
            Operator::make_unary("asin", Jet::asin),
            Operator::make_unary("acos", Jet::acos),
            Operator::make_unary("atan", Jet::atan),
            Operator::make_unary("sinh", Jet::sinh),
            Operator::make_unary("cosh", Jet::cosh),
            Operator::make_unary("tanh", Jet::tanh),
            Operator::make_unary("asinh", Jet::asinh),
            Operator::make_unary("acosh", Jet::acosh),
            Operator::make_unary("atanh", Jet::atanh),
            Operator::make_unary("floor", |a| a.step(Real::floor)),
            Operator::make_unary("round", |a| a.step(Real::round)),
            Operator::make_unary("ceil", |a| a.step(Real::ceil)),
            Operator::make_unary("trunc", |a| a.step(Real::trunc)),
            Operator::make_unary("fract", Jet::fract),
            Operator::make_unary("exp", Jet::exp),
            Operator::make_unary("sqrt", Jet::sqrt),
            Operator::make_unary("cbrt", Jet::cbrt),
            Operator::make_unary("ln", Jet::ln),
            Operator::make_unary("log2", |a| a.log(LN_2)),
            Operator::make_unary("log10", |a| a.log(LN_10)),
            Operator::make_unary("log", Jet::ln),
            Operator::make_constant("PI", Jet::constant(PI)),
            Operator::make_constant("π", Jet::constant(PI)),
            Operator::make_constant("E", Jet::constant(E)),
            Operator::make_constant("e", Jet::constant(E)),
            Operator::make_constant("TAU", Jet::constant(TAU)),
            Operator::make_constant("τ", Jet::constant(TAU)),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use exmex::FloatOpsFactory;

    #[test]
    fn the_operators_are_exmexs_float_operators_by_name() {
        let jets: Vec<&str> = JetOps::make().iter().map(|o| o.repr()).collect();
        let floats: Vec<&str> = FloatOpsFactory::<Real>::make()
            .iter()
            .map(|o| o.repr())
            .collect();
        assert_eq!(jets, floats);
    }

    #[test]
    fn each_function_carries_its_first_and_second_derivative() {
        // against central differences of the values, at a point inside
        // every function's domain
        let f = |op: &Operator<'_, Jet>, x: Jet| -> Jet {
            let mut y = op.constant().unwrap_or_default();
            if let Ok(unary) = op.unary() {
                y = y + unary(x);
            }
            if let Ok(bin) = op.bin() {
                // x on either side of a fixed operand, and on both
                y = y
                    + (bin.apply)(x, Jet::constant(0.8))
                    + (bin.apply)(Jet::constant(1.3), x)
                    + (bin.apply)(x, x + Jet::constant(0.5));
            }
            y
        };
        for op in JetOps::make() {
            if matches!(op.repr(), "floor" | "round" | "ceil" | "trunc" | "signum") {
                continue;
            }
            let at = |x: Real| f(&op, Jet::constant(x)).value;
            // inside the domain: acosh needs x > 1, asin, acos and atanh x < 1
            let x0 = if at(0.37).is_finite() { 0.37 } else { 1.37 };
            let jet = f(&op, Jet::variable(x0));
            let h = 1e-4;
            let first = (at(x0 + h) - at(x0 - h)) / (2.0 * h);
            let second = (at(x0 + h) - 2.0 * at(x0) + at(x0 - h)) / (h * h);
            let name = op.repr();
            assert!((jet.value - at(x0)).abs() < 1e-15, "{name}");
            let close =
                |a: Real, b: Real, tolerance: Real| (a - b).abs() < tolerance * b.abs().max(1.0);
            assert!(
                close(jet.first, first, 1e-6),
                "{name}: {} against {first}",
                jet.first
            );
            assert!(
                close(jet.second, second, 1e-4),
                "{name}: {} against {second}",
                jet.second
            );
        }
    }

    #[test]
    fn a_product_near_the_largest_f64_keeps_its_derivatives_finite() {
        // (1e308·t)·1e-308 = t: the first factor's derivative 1e308 doubled
        // is infinite, against the second's zero derivative
        let t = Jet::variable(0.0);
        let x = Jet::constant(1e308) * t * Jet::constant(1e-308);
        assert_eq!(x.second, 0.0);
        assert!((x.first - 1.0).abs() < 1e-15);
        let y = (Jet::constant(1e308) * t) / Jet::constant(1e308);
        assert_eq!(y.second, 0.0);
    }

    #[test]
    fn a_power_with_a_unit_exponent_has_no_second_derivative_at_zero() {
        let x = Jet::variable(0.0).powf(Jet::constant(1.0));
        assert_eq!((x.value, x.first, x.second), (0.0, 1.0, 0.0));
        let x = Jet::variable(0.0).powf(Jet::constant(2.0));
        assert_eq!((x.value, x.first, x.second), (0.0, 0.0, 2.0));
    }
}
