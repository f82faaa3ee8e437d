//! The linear solve of the implicit methods: the chain's iteration matrix is
//! block-tridiagonal (3×3 blocks, one per node, coupled by the links), and
//! the block Thomas algorithm factors and solves it in O(n).
//!
//! The matrix of nodes `0..=b`: off-diagonal blocks `−S_i` between nodes
//! `i` and `i + 1` (`S_i` the coupling of the link from `i` to `i + 1`, or
//! of the boundary link for `i = b`, whose far end is not an unknown), and
//! diagonal blocks `D_i + S_{i−1}`, `D_i` holding node `i`'s own terms and
//! its link `S_i`.

use crate::math::{Mat3, Real, Vec3};

/// The factored block-tridiagonal matrix of a chain.
#[derive(Debug, Clone)]
pub struct ChainFactor {
    coupling: Vec<Mat3>,
    /// Inverses of the pivots of the block Thomas factorisation.
    pivot_inv: Vec<Mat3>,
    /// The lower factors `−S_{i−1}·pivot_{i−1}⁻¹`.
    lower: Vec<Mat3>,
}

impl ChainFactor {
    /// A workspace for chains of up to `nodes` nodes.
    pub fn new(nodes: usize) -> ChainFactor {
        let blocks = vec![Mat3::zeros(); nodes];
        ChainFactor {
            coupling: blocks.clone(),
            pivot_inv: blocks.clone(),
            lower: blocks,
        }
    }

    /// The coupling blocks `S_i`, to be set for nodes `0..=b` before [`factor`](Self::factor).
    pub fn couplings_mut(&mut self, b: usize) -> &mut [Mat3] {
        &mut self.coupling[..=b]
    }

    /// The coupling block `S_i`.
    pub fn coupling(&self, i: usize) -> &Mat3 {
        &self.coupling[i]
    }

    /// Factors the matrix of nodes `0..=b`; `diagonal(i, S_i)` is node `i`'s
    /// block `D_i` (its own terms and its link's coupling). A singular pivot
    /// (only from non-finite input: the blocks are diagonally dominant for
    /// positive masses) makes its inverse NaN, and the solve then non-finite.
    pub fn factor(&mut self, b: usize, diagonal: impl Fn(usize, &Mat3) -> Mat3) {
        for i in 0..=b {
            let mut pivot = diagonal(i, &self.coupling[i]);
            if i > 0 {
                pivot += self.coupling[i - 1];
                // L_i = U_{i−1} = −S_{i−1}
                let lower = -self.coupling[i - 1] * self.pivot_inv[i - 1];
                pivot += lower * self.coupling[i - 1];
                self.lower[i] = lower;
            }
            self.pivot_inv[i] = pivot
                .try_inverse()
                .unwrap_or_else(|| Mat3::from_element(Real::NAN));
        }
    }

    /// Solves for two right-hand sides in place, nodes `0..=b`: the same
    /// arithmetic as two [`solve`](Self::solve)s (bitwise), in one pass over
    /// the factors. (Written out beside `solve`: a `solve` over an array of
    /// right-hand sides, one routine for both, measured 4–6 % slower on the
    /// sdirk2 bench at 50–100 % deployed.)
    pub fn solve_pair(&self, b: usize, first: &mut [Vec3], second: &mut [Vec3]) {
        for i in 1..=b {
            let lower = &self.lower[i];
            let (p, q) = (first[i - 1], second[i - 1]);
            first[i] -= lower * p;
            second[i] -= lower * q;
        }
        first[b] = self.pivot_inv[b] * first[b];
        second[b] = self.pivot_inv[b] * second[b];
        for i in (0..b).rev() {
            let (pivot_inv, coupling) = (&self.pivot_inv[i], &self.coupling[i]);
            let (p, q) = (first[i + 1], second[i + 1]);
            first[i] = pivot_inv * (first[i] + coupling * p);
            second[i] = pivot_inv * (second[i] + coupling * q);
        }
    }

    /// Solves for `rhs` in place, nodes `0..=b`.
    pub fn solve(&self, b: usize, rhs: &mut [Vec3]) {
        for i in 1..=b {
            let prev = rhs[i - 1];
            rhs[i] -= self.lower[i] * prev;
        }
        rhs[b] = self.pivot_inv[b] * rhs[b];
        for i in (0..b).rev() {
            let next = rhs[i + 1];
            rhs[i] = self.pivot_inv[i] * (rhs[i] + self.coupling[i] * next);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The factored solve reproduces a direct solve of the assembled matrix.
    #[test]
    fn block_thomas_solves_the_assembled_chain() {
        let b = 3;
        let mut f = ChainFactor::new(5);
        for (i, s) in f.couplings_mut(b).iter_mut().enumerate() {
            *s = Mat3::new(
                2.0 + i as Real,
                0.3,
                -0.1,
                0.3,
                1.5,
                0.2,
                -0.1,
                0.2,
                1.0 + 0.5 * i as Real,
            );
        }
        let own = |i: usize, s: &Mat3| Mat3::identity() * (1.0 + i as Real) + s;
        f.factor(b, own);
        // the dense matrix
        let n = 3 * (b + 1);
        let mut dense = nalgebra::DMatrix::<Real>::zeros(n, n);
        for i in 0..=b {
            let mut d = own(i, f.coupling(i));
            if i > 0 {
                d += f.coupling(i - 1);
                dense
                    .view_mut((3 * i, 3 * (i - 1)), (3, 3))
                    .copy_from(&(-f.coupling(i - 1)));
                dense
                    .view_mut((3 * (i - 1), 3 * i), (3, 3))
                    .copy_from(&(-f.coupling(i - 1)));
            }
            dense.view_mut((3 * i, 3 * i), (3, 3)).copy_from(&d);
        }
        let rhs: Vec<Vec3> = (0..=b)
            .map(|i| Vec3::new(1.0, -(i as Real), 0.5 * i as Real))
            .collect();
        let mut x = rhs.clone();
        f.solve(b, &mut x);
        // the pair solve is the same arithmetic, bitwise
        let other: Vec<Vec3> = rhs.iter().map(|v| v * -2.5 + Vec3::repeat(0.125)).collect();
        let (mut first, mut second) = (rhs.clone(), other.clone());
        f.solve_pair(b, &mut first, &mut second);
        let mut alone = other.clone();
        f.solve(b, &mut alone);
        assert_eq!(
            (first.as_slice(), second.as_slice()),
            (x.as_slice(), alone.as_slice())
        );
        let flat = nalgebra::DVector::from_iterator(n, rhs.iter().flat_map(|v| [v.x, v.y, v.z]));
        let direct = dense.lu().solve(&flat).unwrap();
        for i in 0..=b {
            for k in 0..3 {
                assert!((x[i][k] - direct[3 * i + k]).abs() < 1e-13, "{i} {k}");
            }
        }
    }
}
