//! The linear solve of the implicit methods: the chain's iteration matrix is
//! block-tridiagonal (3×3 blocks, one per node, coupled by the links), and
//! block Gaussian elimination from both ends toward the middle node (a
//! twisted block Thomas algorithm) factors and solves it in O(n). The two
//! ends' sweeps are independent, and each pass runs them side by side: on
//! the sdirk2 bench (n = 100 and 400, 10 ms) a node-step took 9–14 % less
//! than with one sweep from the tip (282–299 ns against 318–335 at n = 100).
//!
//! The matrix of nodes `0..=b`: off-diagonal blocks `−S_i` between nodes
//! `i` and `i + 1` (`S_i` the coupling of the link from `i` to `i + 1`, or
//! of the boundary link for `i = b`, whose far end is not an unknown), and
//! diagonal blocks `D_i + S_{i−1}`, `D_i` holding node `i`'s own terms and
//! its link `S_i`.

use crate::math::{Mat3, Real, Vec3};

/// A 3×3 block factored by Gaussian elimination, `A = L·U` (`L` unit lower
/// triangular), in its natural order: the pivots are positive-real (a
/// mass, the links' stiffness and damping, which are symmetric positive
/// semi-definite, less the rotating frame's small centrifugal and skew
/// Coriolis terms), for which elimination needs no pivoting (for a
/// symmetric positive definite block its growth factor is at most 1).
/// Solving with the factors instead of multiplying by an explicit inverse
/// matters for a stiff chain: an inverse's error is relative to its
/// largest entry, `1/m`, which swamps the stiff links' `1/(c·(hγ)²)` the
/// next pivot's Schur complement is made of.
#[derive(Debug, Clone, Copy, Default)]
struct BlockLu {
    /// `L`'s multipliers `l₁₀`, `l₂₀`, `l₂₁`.
    lower: [Real; 3],
    /// `U`'s entries above the diagonal, `u₀₁`, `u₀₂`, `u₁₂`.
    upper: [Real; 3],
    /// The reciprocals of `U`'s diagonal (infinite for a zero pivot: the
    /// solve is then non-finite).
    inv_diagonal: [Real; 3],
}

impl BlockLu {
    #[inline(always)]
    fn of(a: &Mat3) -> BlockLu {
        let inv0 = 1.0 / a[(0, 0)];
        let (l10, l20) = (a[(1, 0)] * inv0, a[(2, 0)] * inv0);
        let (u01, u02) = (a[(0, 1)], a[(0, 2)]);
        let a11 = a[(1, 1)] - l10 * u01;
        let u12 = a[(1, 2)] - l10 * u02;
        let a21 = a[(2, 1)] - l20 * u01;
        let a22 = a[(2, 2)] - l20 * u02;
        let inv1 = 1.0 / a11;
        let l21 = a21 * inv1;
        BlockLu {
            lower: [l10, l20, l21],
            upper: [u01, u02, u12],
            inv_diagonal: [inv0, inv1, 1.0 / (a22 - l21 * u12)],
        }
    }

    /// `A⁻¹·b`.
    #[inline(always)]
    fn solve(&self, b: &Vec3) -> Vec3 {
        let [l10, l20, l21] = self.lower;
        let [u01, u02, u12] = self.upper;
        let [d0, d1, d2] = self.inv_diagonal;
        let y1 = b.y - l10 * b.x;
        let y2 = b.z - l20 * b.x - l21 * y1;
        let x2 = y2 * d2;
        let x1 = (y1 - u12 * x2) * d1;
        let x0 = (b.x - u01 * x1 - u02 * x2) * d0;
        Vec3::new(x0, x1, x2)
    }

    /// `A⁻¹·B`.
    #[inline(always)]
    fn solve_matrix(&self, b: &Mat3) -> Mat3 {
        Mat3::from_columns(&[
            self.solve(&b.column(0).into_owned()),
            self.solve(&b.column(1).into_owned()),
            self.solve(&b.column(2).into_owned()),
        ])
    }
}

/// The factored block-tridiagonal matrix of a chain, eliminated from both
/// ends toward a middle node (a twisted factorisation): the tip's half from
/// node 0 down, the boundary's half from node `b` up. The two sweeps do not
/// depend on each other, so each pass runs them side by side, and a pass is
/// a chain of dependent 3×3 products half as long as one sweep's.
#[derive(Debug, Clone)]
pub struct ChainFactor {
    coupling: Vec<Mat3>,
    /// The pivots' LU factors, for the solves.
    pivot: Vec<BlockLu>,
    /// The elimination factors, by [`BlockLu`] solves: `pivot_i⁻¹·S_i`
    /// toward the tip's side (`i < m`), `pivot_i⁻¹·S_{i−1}` toward the
    /// boundary's (`i > m`), `m` = [`middle`].
    elimination: Vec<Mat3>,
}

/// The node where the two sweeps of a chain of nodes `0..=b` meet.
fn middle(b: usize) -> usize {
    b / 2
}

impl ChainFactor {
    /// A workspace for chains of up to `nodes` nodes.
    pub fn new(nodes: usize) -> ChainFactor {
        let blocks = vec![Mat3::zeros(); nodes];
        ChainFactor {
            coupling: blocks.clone(),
            pivot: vec![BlockLu::default(); nodes],
            elimination: blocks,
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

    /// Node `i`'s whole diagonal block: `D_i` and the link before it.
    #[inline(always)]
    fn diagonal_block(&self, i: usize, diagonal: &impl Fn(usize, &Mat3) -> Mat3) -> Mat3 {
        let own = diagonal(i, &self.coupling[i]);
        if i > 0 {
            own + self.coupling[i - 1]
        } else {
            own
        }
    }

    /// Factors the matrix of nodes `0..=b`; `diagonal(i, S_i)` is node `i`'s
    /// block `D_i` (its own terms and its link's coupling). A singular pivot
    /// (only from non-finite input: the blocks are diagonally dominant for
    /// positive masses) makes its LU's reciprocal infinite or NaN, and the
    /// solve then non-finite.
    ///
    /// The pivots' Schur complements, `S − S·pivot⁻¹·S` with `S` a stiff
    /// link's `c·(hγ)²`, are formed from LU solves, not from the explicit
    /// inverse: an inverse's error is relative to its largest entry, the
    /// soft directions' `1/m`, and times `S` twice that is `ε·c·(hγ)²·κ`,
    /// against a complement of the order of `m` (κ = c·(hγ)²/m). On the
    /// paper's heliogyro at c = 1e9 N/m the inverse's complements left the
    /// solve 5–50 % off a dense LU solve of the same matrix, and Newton's
    /// iteration contracting only by that: 8.4 iterations a stage, 6.2 with
    /// these (sdirk2 at the default tolerance).
    ///
    /// The solves use the same LU factors. With the pivots' inverses there,
    /// the solve was 6.3e-3 off (the test below), and at Newton's round-off
    /// floor the iteration wandered: the stiff links' force noise,
    /// `c·ulp(x)`, reaches the body's `Ω̇` through the boundary link, and
    /// the update cancels it against the chain's reaction only to the
    /// solve's error. On sunlit-heliogyro (c = 1e9 N/m, sdirk2 at the
    /// default tolerance) 564 of 8 278 stages then failed at the 20
    /// iterations allowed, wandering between 1 and 30 tolerances, and 595
    /// of 3 802 steps were rejected; with the factors, 4 of 1 622.
    pub fn factor(&mut self, b: usize, diagonal: impl Fn(usize, &Mat3) -> Mat3) {
        let m = middle(b);
        // side by side: node j from the tip, node b − j from the boundary
        for j in 0..b - m {
            if j < m {
                let pivot = BlockLu::of(&self.tip_side_pivot(j, &diagonal));
                self.elimination[j] = pivot.solve_matrix(&self.coupling[j]);
                self.pivot[j] = pivot;
            }
            let i = b - j;
            let pivot = BlockLu::of(&self.boundary_side_pivot(i, b, &diagonal));
            self.elimination[i] = pivot.solve_matrix(&self.coupling[i - 1]);
            self.pivot[i] = pivot;
        }
        // the middle node: eliminated from the tip, then the boundary's side
        let mut pivot = self.tip_side_pivot(m, &diagonal);
        if m < b {
            pivot -= self.coupling[m] * self.elimination[m + 1];
        }
        self.pivot[m] = BlockLu::of(&pivot);
    }

    /// Node `j`'s pivot with the tip's nodes before it eliminated.
    #[inline(always)]
    fn tip_side_pivot(&self, j: usize, diagonal: &impl Fn(usize, &Mat3) -> Mat3) -> Mat3 {
        let mut pivot = self.diagonal_block(j, diagonal);
        if j > 0 {
            pivot -= self.coupling[j - 1] * self.elimination[j - 1];
        }
        pivot
    }

    /// Node `i`'s pivot with the boundary's nodes after it (to `b`) eliminated.
    #[inline(always)]
    fn boundary_side_pivot(
        &self,
        i: usize,
        b: usize,
        diagonal: &impl Fn(usize, &Mat3) -> Mat3,
    ) -> Mat3 {
        let mut pivot = self.diagonal_block(i, diagonal);
        if i < b {
            pivot -= self.coupling[i] * self.elimination[i + 1];
        }
        pivot
    }

    /// Solves for two right-hand sides in place, nodes `0..=b`: the same
    /// arithmetic as two [`solve`](Self::solve)s (bitwise), in one pass over
    /// the factors. (Written out beside `solve`: a `solve` over an array of
    /// right-hand sides, one routine for both, measured 4–6 % slower on the
    /// sdirk2 bench at 50–100 % deployed.)
    pub fn solve_pair(&self, b: usize, first: &mut [Vec3], second: &mut [Vec3]) {
        let m = middle(b);
        for j in 0..b - m {
            if j < m {
                let pivot = &self.pivot[j];
                if j > 0 {
                    let s = &self.coupling[j - 1];
                    let (p, q) = (first[j - 1], second[j - 1]);
                    first[j] += s * p;
                    second[j] += s * q;
                }
                first[j] = pivot.solve(&first[j]);
                second[j] = pivot.solve(&second[j]);
            }
            let i = b - j;
            let pivot = &self.pivot[i];
            if j > 0 {
                let s = &self.coupling[i];
                let (p, q) = (first[i + 1], second[i + 1]);
                first[i] += s * p;
                second[i] += s * q;
            }
            first[i] = pivot.solve(&first[i]);
            second[i] = pivot.solve(&second[i]);
        }
        if m > 0 {
            let s = &self.coupling[m - 1];
            let (p, q) = (first[m - 1], second[m - 1]);
            first[m] += s * p;
            second[m] += s * q;
        }
        if m < b {
            let s = &self.coupling[m];
            let (p, q) = (first[m + 1], second[m + 1]);
            first[m] += s * p;
            second[m] += s * q;
        }
        first[m] = self.pivot[m].solve(&first[m]);
        second[m] = self.pivot[m].solve(&second[m]);
        for j in 1..=b - m {
            if j <= m {
                let (i, e) = (m - j, &self.elimination[m - j]);
                let (p, q) = (first[i + 1], second[i + 1]);
                first[i] += e * p;
                second[i] += e * q;
            }
            let (i, e) = (m + j, &self.elimination[m + j]);
            let (p, q) = (first[i - 1], second[i - 1]);
            first[i] += e * p;
            second[i] += e * q;
        }
    }

    /// Solves for `rhs` in place, nodes `0..=b`.
    pub fn solve(&self, b: usize, rhs: &mut [Vec3]) {
        let m = middle(b);
        for j in 0..b - m {
            if j < m {
                if j > 0 {
                    let prev = rhs[j - 1];
                    rhs[j] += self.coupling[j - 1] * prev;
                }
                rhs[j] = self.pivot[j].solve(&rhs[j]);
            }
            let i = b - j;
            if j > 0 {
                let next = rhs[i + 1];
                rhs[i] += self.coupling[i] * next;
            }
            rhs[i] = self.pivot[i].solve(&rhs[i]);
        }
        if m > 0 {
            let prev = rhs[m - 1];
            rhs[m] += self.coupling[m - 1] * prev;
        }
        if m < b {
            let next = rhs[m + 1];
            rhs[m] += self.coupling[m] * next;
        }
        rhs[m] = self.pivot[m].solve(&rhs[m]);
        for j in 1..=b - m {
            if j <= m {
                let i = m - j;
                let next = rhs[i + 1];
                rhs[i] += self.elimination[i] * next;
            }
            let i = m + j;
            let prev = rhs[i - 1];
            rhs[i] += self.elimination[i] * prev;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dense matrix of `f`'s chain of nodes `0..=b` with node blocks `own`.
    fn assembled(
        f: &ChainFactor,
        b: usize,
        own: impl Fn(usize, &Mat3) -> Mat3,
    ) -> nalgebra::DMatrix<Real> {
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
        dense
    }

    /// A stiff chain, as the paper's blade at c = 1e9 N/m and a 0.1 s step
    /// makes it (c·(hγ)² = 8.6e5 N/m along each link against a node mass
    /// of 1.8e-4 kg, κ ≈ 5e9, slightly kinked links, a skew Coriolis part
    /// and a small geometric stiffness), is solved within 1e-5 of a dense LU
    /// solve with partial pivoting, relative to the solution's largest
    /// component: the solve serves Newton's iteration, which contracts by
    /// its linear solve's relative error, and at its round-off floor it
    /// cancels the stiff links' force noise against the body's torque by
    /// that error. These are 2.8e-8 off; Schur complements from the
    /// pivots' explicit inverses were 7.1e-2 off, and with LU-solved
    /// complements but the pivots' explicit inverses in the solves,
    /// 6.3e-3 (7.5e-3 with one sweep from the tip).
    #[test]
    fn block_thomas_solves_a_stiff_kinked_chain_within_1e_5_of_dense_lu() {
        let b = 15;
        let (mass, axial, sideways, coriolis) = (1.8e-4, 8.6e5, 5e-6, 1e-2);
        let mut f = ChainFactor::new(b + 1);
        for (i, s) in f.couplings_mut(b).iter_mut().enumerate() {
            let angle = 0.2 + 0.03 * (i as Real).sin();
            let tilt = 1e-3 * (i as Real * 0.7).cos();
            let e = Vec3::new(angle.cos(), angle.sin(), tilt).normalize();
            let axial_part = e * e.transpose();
            *s = axial_part * axial + (Mat3::identity() - axial_part) * sideways;
        }
        let skew = Mat3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let own = |_: usize, s: &Mat3| Mat3::identity() * mass + s - skew * (mass * coriolis);
        f.factor(b, own);
        let dense = assembled(&f, b, own);
        let rhs: Vec<Vec3> = (0..=b)
            .map(|i| Vec3::new((i as Real).cos(), 1e-3 * i as Real, -0.5) * 1e-6)
            .collect();
        let mut x = rhs.clone();
        f.solve(b, &mut x);
        let flat =
            nalgebra::DVector::from_iterator(3 * (b + 1), rhs.iter().flat_map(|v| [v.x, v.y, v.z]));
        let direct = dense.lu().solve(&flat).unwrap();
        let largest = direct.amax();
        for i in 0..=b {
            for k in 0..3 {
                let error = (x[i][k] - direct[3 * i + k]).abs() / largest;
                assert!(
                    error < 1e-5,
                    "node {i}, component {k}: {error:e} of the solution"
                );
            }
        }
    }

    /// The factored solve reproduces a direct solve of the assembled matrix.
    #[test]
    fn block_thomas_solves_the_assembled_chain() {
        // every split of the two sweeps: the middle alone (b = 0), no tip
        // half (b = 1), halves of equal and of unequal length
        for b in 0..=5 {
            let mut f = ChainFactor::new(7);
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
            let dense = assembled(&f, b, own);
            let n = 3 * (b + 1);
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
                (x.as_slice(), alone.as_slice()),
                "b = {b}"
            );
            let flat =
                nalgebra::DVector::from_iterator(n, rhs.iter().flat_map(|v| [v.x, v.y, v.z]));
            let direct = dense.lu().solve(&flat).unwrap();
            for i in 0..=b {
                for k in 0..3 {
                    assert!(
                        (x[i][k] - direct[3 * i + k]).abs() < 1e-13,
                        "b = {b}: {i} {k}"
                    );
                }
            }
        }
    }
}
