//! The Butcher tableaus of the implicit methods: stiffly accurate, singly
//! diagonally implicit, L-stable, with an embedded pair of one order less.

use crate::integrate::MethodProperties;
use crate::math::Real;

/// The most stages a tableau has.
pub const MAX_STAGES: usize = 4;

/// A stiffly accurate SDIRK tableau: `y_{n+1}` is the last stage, so the
/// weights `b` are the last row of `a`. Every stage is implicit (no
/// ESDIRK's explicit first stage: that one evaluates `f(y_n)` right at a
/// descent, where the new boundary link has zero length).
#[derive(Debug, Clone, PartialEq)]
pub struct Tableau {
    /// Number of stages `s` (≤ [`MAX_STAGES`]).
    pub stages: usize,
    /// The diagonal `a_ii = γ`.
    pub gamma: Real,
    /// `a_ij`, `j < i`.
    pub a: [[Real; MAX_STAGES]; MAX_STAGES],
    /// Stage times `c_i` as fractions of the step.
    pub c: [Real; MAX_STAGES],
    /// The embedded weights `b̂` (the error estimate is `h·Σ (b_j − b̂_j)·K_j`).
    pub embedded: [Real; MAX_STAGES],
    /// Order of the method.
    pub order: u32,
    /// Order of the embedded method (the local error estimate is `O(h^(p̂+1))`).
    pub embedded_order: u32,
}

impl Tableau {
    /// The order `k` of the local error estimate, `O(h^k)`: `p̂ + 1`.
    pub const fn error_order(&self) -> u32 {
        self.embedded_order + 1
    }

    /// What a method of this tableau is: implicit (every stage), with the
    /// embedded pair's error estimate, and L-stable, so bound by no
    /// stability limit.
    pub const fn properties(&self) -> MethodProperties {
        MethodProperties {
            implicit: true,
            error_order: Some(self.error_order()),
            stability_bound: false,
            order: self.order,
            stages: self.stages as u32,
        }
    }

    /// The weight `b_j` (the last row of `a`, the diagonal `γ` last).
    pub fn weight(&self, j: usize) -> Real {
        if j + 1 == self.stages {
            self.gamma
        } else {
            self.a[self.stages - 1][j]
        }
    }

    /// The error weight `b_j − b̂_j`.
    pub fn error_weight(&self, j: usize) -> Real {
        self.weight(j) - self.embedded[j]
    }
}

/// `γ = 1 − 1/√2` of [`SDIRK2`].
const SDIRK2_GAMMA: Real = 1.0 - std::f64::consts::FRAC_1_SQRT_2;

/// Alexander's two-stage SDIRK of order 2, L-stable, with the first-order
/// embedding `ŷ = y + h·K1` (error `hγ·(K2 − K1)`).
pub const SDIRK2: Tableau = Tableau {
    stages: 2,
    gamma: SDIRK2_GAMMA,
    a: [
        [0.0; MAX_STAGES],
        [1.0 - SDIRK2_GAMMA, 0.0, 0.0, 0.0],
        [0.0; MAX_STAGES],
        [0.0; MAX_STAGES],
    ],
    c: [SDIRK2_GAMMA, 1.0, 0.0, 0.0],
    embedded: [1.0, 0.0, 0.0, 0.0],
    order: 2,
    embedded_order: 1,
};

/// `γ` of [`SDIRK3`]: the root of `γ³ − 3γ² + 3γ/2 − 1/6 = 0` in (1/6, 1/2)
/// that makes the three-stage method L-stable.
const SDIRK3_GAMMA: Real = 0.435_866_521_508_459;

/// `c_2 = (1 + γ)/2` of [`SDIRK3`].
const SDIRK3_C2: Real = 0.5 * (1.0 + SDIRK3_GAMMA);

/// Alexander's three-stage SDIRK of order 3, L-stable and stiffly accurate
/// (Alexander 1977, Theorem 5; Hairer & Wanner II, IV.6, (6.18)), with the
/// second-order embedding on the first two stages (`b̂_3 = 0`, `Σb̂ = 1`,
/// `Σb̂c = 1/2`).
pub const SDIRK3: Tableau = Tableau {
    stages: 3,
    gamma: SDIRK3_GAMMA,
    a: [
        [0.0; MAX_STAGES],
        [SDIRK3_C2 - SDIRK3_GAMMA, 0.0, 0.0, 0.0],
        [
            -(6.0 * SDIRK3_GAMMA * SDIRK3_GAMMA - 16.0 * SDIRK3_GAMMA + 1.0) / 4.0,
            (6.0 * SDIRK3_GAMMA * SDIRK3_GAMMA - 20.0 * SDIRK3_GAMMA + 5.0) / 4.0,
            0.0,
            0.0,
        ],
        [0.0; MAX_STAGES],
    ],
    c: [SDIRK3_GAMMA, SDIRK3_C2, 1.0, 0.0],
    embedded: [
        1.0 - (0.5 - SDIRK3_GAMMA) / (SDIRK3_C2 - SDIRK3_GAMMA),
        (0.5 - SDIRK3_GAMMA) / (SDIRK3_C2 - SDIRK3_GAMMA),
        0.0,
        0.0,
    ],
    order: 3,
    embedded_order: 2,
};

#[cfg(test)]
mod tests {
    use super::*;

    /// The full matrix `A` (with its diagonal).
    fn full(t: &Tableau) -> Vec<Vec<Real>> {
        (0..t.stages)
            .map(|i| {
                (0..t.stages)
                    .map(|j| match j.cmp(&i) {
                        std::cmp::Ordering::Less => t.a[i][j],
                        std::cmp::Ordering::Equal => t.gamma,
                        std::cmp::Ordering::Greater => 0.0,
                    })
                    .collect()
            })
            .collect()
    }

    /// The order conditions up to order 3 for weights `b` (Hairer, Nørsett
    /// & Wanner I, II.2): `Σb = 1`, `Σbc = 1/2`, `Σbc² = 1/3`, `ΣbAc = 1/6`.
    fn order_of(t: &Tableau, b: &[Real]) -> u32 {
        let a = full(t);
        let s = t.stages;
        let c = &t.c[..s];
        let dot = |x: &[Real]| -> Real { b.iter().zip(x).map(|(p, q)| p * q).sum() };
        let ac: Vec<Real> = (0..s)
            .map(|i| (0..s).map(|j| a[i][j] * c[j]).sum())
            .collect();
        let c2: Vec<Real> = c.iter().map(|x| x * x).collect();
        let close = |x: Real, y: Real| (x - y).abs() < 1e-11;
        let mut order = 0;
        if close(b.iter().sum(), 1.0) {
            order = 1;
            if close(dot(c), 0.5) {
                order = 2;
                if close(dot(&c2), 1.0 / 3.0) && close(dot(&ac), 1.0 / 6.0) {
                    order = 3;
                }
            }
        }
        order
    }

    #[test]
    fn tableaus_have_their_orders_and_are_consistent() {
        for t in [&SDIRK2, &SDIRK3] {
            let a = full(t);
            // row sums are the stage times
            for (i, (row, c)) in a.iter().zip(t.c).enumerate() {
                let sum: Real = row.iter().sum();
                assert!((sum - c).abs() < 1e-11, "row {i}: {sum} vs {c}");
            }
            let b: Vec<Real> = (0..t.stages).map(|j| t.weight(j)).collect();
            assert_eq!(b, a[t.stages - 1], "stiffly accurate");
            assert_eq!(order_of(t, &b), t.order);
            assert_eq!(order_of(t, &t.embedded[..t.stages]), t.embedded_order);
        }
    }

    #[test]
    fn both_methods_are_l_stable() {
        // R(z) = 1 + z·bᵀ(I − zA)⁻¹1 → 0 as z → −∞ (stiffly accurate and A
        // invertible on the implicit stages), and |R(iy)| ≤ 1.
        type Complex = nalgebra::Complex<Real>;
        for t in [&SDIRK2, &SDIRK3] {
            let stability = |z: Complex| {
                let a = full(t);
                let s = t.stages;
                // the stages of y' = λy from y = 1: Y_i = 1 + z·Σ_j a_ij·Y_j
                let mut y = vec![Complex::new(0.0, 0.0); s];
                for i in 0..s {
                    let mut sum = Complex::new(1.0, 0.0);
                    for j in 0..i {
                        sum += z * a[i][j] * y[j];
                    }
                    y[i] = sum / (1.0 - z * a[i][i]);
                }
                y[s - 1]
            };
            assert!(stability(Complex::new(-1e12, 0.0)).norm() < 1e-9);
            for im in [0.1, 1.0, 3.0, 10.0, 100.0, 1e4] {
                let r = stability(Complex::new(0.0, im)).norm();
                assert!(r <= 1.0 + 1e-12, "{im}: |R| = {r}");
            }
        }
    }
}
