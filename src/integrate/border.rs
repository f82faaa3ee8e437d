//! The scalar unknowns that border the chain's in an implicit stage's
//! Newton iteration: the body's `Ω̇` (coupled to every node by the frame's
//! inertial terms and to the boundary node by the link's torque) and a
//! dynamic reel's `φ̈` (coupled to the boundary node by the link's paid-out
//! rest length). Their rows and columns are the model's Jacobian beside the
//! chain's block-tridiagonal one; the method solves the bordered system
//! through them and never reads which unknown is which. A new scalar
//! degree of freedom that couples to the chain adds its row and column here.

use crate::integrate::chain_solve::ChainFactor;
use crate::math::{Mat3, Real, Vec3};
use crate::model::Model;
use crate::model::dynamics::{
    ReelCoupling, inertial_jacobian, inertial_spin_derivatives, reel_coupling,
    spin_acceleration_row,
};
use crate::model::links::{BoundaryEnds, LinkJacobian};
use crate::model::state::{Rates, SCALAR_UNKNOWNS, Scalars};

/// A stage's scalar unknowns `[Ω̇, φ̈]` [rad/s²] (each 0 where there is none).
pub(super) type Unknowns = [Real; SCALAR_UNKNOWNS];

/// The border of a stage's iteration matrix, from its last factorisation.
#[derive(Debug, Clone)]
pub(super) struct ScalarBorder {
    /// `∂Ω̇/∂A_b` of the boundary node, with a spacecraft.
    torque_row: Vec3,
    /// The boundary link's far end [m], where its reaction acts on the body.
    anchor: Vec3,
    /// `K⁻¹` times `Ω̇`'s column (the Euler term, and the centrifugal and
    /// Coriolis terms through `Ω = Ω_known + hγ·Ω̇`), rows scaled by `m_i`.
    spin_column: Vec<Vec3>,
    /// A dynamic reel's border.
    reel: ReelBorder,
    /// `hγ·∂Ω̇/∂Ω` of the spin control's torque (0 without one): `Ω̇`'s own
    /// diagonal through the stage's `Ω = Ω_known + hγ·Ω̇`.
    spin_own: Real,
}

/// A dynamic reel's border of a stage's iteration matrix, from the last
/// factorisation: with `A_b` the boundary node's unknown and `φ̈` the reel's
/// (which move positions by `(hγ)²` and velocities by `hγ` times themselves).
#[derive(Debug, Clone)]
struct ReelBorder {
    /// The boundary link's derivatives by the reel and node.
    coupling: ReelCoupling,
    /// `K⁻¹·g`: `g` the chain's column of `φ̈` (nonzero at the boundary
    /// node: `∂F/∂φ̈`), `K` the chain's matrix.
    column: Vec<Vec3>,
    /// `∂Ω̇/∂φ̈`.
    spin: Real,
    /// `∂φ̈/∂A_b` (the reel's row).
    row: Vec3,
    /// `∂φ̈/∂φ̈` through the stage's `φ` and `φ̇`.
    own: Real,
}

impl ScalarBorder {
    /// A border for a chain of `nodes` nodes.
    pub fn new(nodes: usize) -> ScalarBorder {
        let zeros = vec![Vec3::zeros(); nodes];
        ScalarBorder {
            torque_row: Vec3::zeros(),
            anchor: Vec3::zeros(),
            spin_column: zeros.clone(),
            reel: ReelBorder {
                coupling: ReelCoupling::ZERO,
                column: zeros,
                spin: 0.0,
                row: Vec3::zeros(),
                own: 0.0,
            },
            spin_own: 0.0,
        }
    }

    /// The unknowns' part of every pivot, per unit mass: `∂a/∂x·(hγ)² +
    /// ∂a/∂v·hγ` of the centrifugal, Euler (at the guessed `unknowns`) and
    /// Coriolis terms at the stage's `scalars` (`hg` = `hγ` [s]); 0 in a
    /// fixed frame.
    pub fn pivot_term<const SPINNING: bool>(
        model: &Model,
        scalars: &Scalars,
        unknowns: Unknowns,
        hg: Real,
    ) -> Mat3 {
        match (SPINNING, &model.spacecraft) {
            (true, Some(sc)) => {
                let [spin_accel, _] = unknowns;
                let (by_position, by_velocity) =
                    inertial_jacobian(sc, scalars.spin_rate(), spin_accel);
                by_position * (hg * hg) + by_velocity * hg
            }
            _ => Mat3::zeros(),
        }
    }

    /// The border's rows and columns after the chain's factorisation
    /// `chain`, at the stage of time `t` [s] with `descended` nodes off,
    /// the bobbin at `bobbin` (rad, rad/s), the stage's `scalars`, the
    /// nodes at `pos`, `vel` and the boundary link's anchor at `anchor` [m].
    pub fn factor<const SPINNING: bool>(
        &mut self,
        model: &Model,
        (t, descended, bobbin, scalars): (Real, usize, (Real, Real), &Scalars),
        (anchor, pos, vel): (&Vec3, &[Vec3], &[Vec3]),
        chain: &ChainFactor,
        hg: Real,
    ) {
        let b = descended - 1;
        if SPINNING {
            let sc = model
                .spacecraft
                .as_ref()
                .expect("SPINNING requires a spacecraft");
            self.torque_row = spin_acceleration_row(sc, anchor, chain.coupling(b));
            self.anchor = *anchor;
            // the control's ∂M_c/∂Ω by a central difference (its dependence
            // on ψ and a dynamic reel is left out: an inexact Newton there)
            if sc.torque.is_some() {
                let (omega, psi) = (scalars.spin_rate(), scalars.spin_angle());
                let d = Real::EPSILON.cbrt() * omega.abs().max(1e-3);
                let torque = |w: Real| sc.control_torque(t, (w, psi), bobbin);
                let slope = (torque(omega + d) - torque(omega - d)) / (2.0 * d);
                self.spin_own = hg * slope / sc.inertia;
            }
        }
        if let Some(reel) = model.bobbin.law.reel() {
            let ends = BoundaryEnds::of(descended, pos, vel);
            let c = reel_coupling(model, reel, t, descended, bobbin, &ends, hg);
            let column = &mut self.reel.column;
            column[..b].fill(Vec3::zeros());
            column[b] = (c.force_wrt_angle * hg + c.force_wrt_rate) * hg;
            chain.solve(b, column);
            self.reel.spin = (c.spin_wrt_angle * hg + c.spin_wrt_rate) * hg;
            self.reel.row = (c.reel_wrt_position * hg + c.reel_wrt_velocity) * hg;
            self.reel.own = (c.reel_wrt_angle * hg + c.reel_wrt_rate) * hg;
            self.reel.coupling = c;
        }
    }

    /// One Newton iteration's bordered solve, the boundary node `b`: with
    /// the chain's right-hand side `residual` (rows scaled by `m_i`:
    /// `m·(a − A)`), the right-hand side's `rates` at the iterate (the
    /// stage's nodes at `pos`, `vel`, its `scalars`, its `unknowns`), solves
    /// the chain with `chain`'s factors and the border by its Schur
    /// complement; `residual` then holds the nodes' update. Returns the
    /// unknowns' updates.
    #[allow(clippy::too_many_arguments)]
    pub fn solve<const SPINNING: bool>(
        &mut self,
        model: &Model,
        (pos, vel, scalars): (&[Vec3], &[Vec3], &Scalars),
        unknowns: Unknowns,
        rates: &Rates,
        chain: &ChainFactor,
        residual: &mut [Vec3],
        b: usize,
        hg: Real,
    ) -> Unknowns {
        let [spin_accel, reel_accel] = unknowns;
        let spin_residual = spin_accel - rates.spin_accel;
        if SPINNING {
            let sc = model
                .spacecraft
                .as_ref()
                .expect("SPINNING requires a spacecraft");
            let omega = scalars.spin_rate();
            for i in 0..=b {
                // the columns of Ω̇ (the Euler term) and of Ω (centrifugal
                // and Coriolis, through Ω = Ω_known + hγ·Ω̇), scaled by m_i
                let (g, by_spin_rate) = inertial_spin_derivatives(sc, &pos[i], &vel[i], omega);
                let m = model.mass[i];
                residual[i] += g * (spin_residual * m);
                self.spin_column[i] = (g + by_spin_rate * hg) * m;
            }
            chain.solve_pair(b, residual, &mut self.spin_column);
        } else {
            chain.solve(b, residual);
        }
        if model.bobbin.law.reel().is_some() {
            let reel_residual = rates.reel_accel - reel_accel;
            self.reel_update::<SPINNING>(b, spin_residual, reel_residual, residual)
        } else if SPINNING {
            let q = &self.torque_row;
            let spin_update = (q.dot(&residual[b]) - spin_residual)
                / (1.0 - self.spin_own - q.dot(&self.spin_column[b]));
            for (r, z) in residual[..=b].iter_mut().zip(&self.spin_column) {
                *r += z * spin_update;
            }
            [spin_update, 0.0]
        } else {
            [0.0, 0.0]
        }
    }

    /// The error's carriage through a solved stage
    /// ([`Dirk`](super::Dirk)'s transport), the boundary node `b`: with the
    /// chain's right-hand side `residual` (rows scaled by `m_i`: the
    /// linearised force of the stage's error with its unknowns' part left
    /// out), that error's boundary node `x_b` [m], `v_b` [m/s] and spin
    /// rate's `spin_rate` [rad/s], the boundary link's Jacobian `boundary`,
    /// solves the bordered system as the stage's last iteration did (its
    /// factorisation and `Ω̇`'s column); `residual` then holds the nodes'
    /// error of the acceleration. Returns that of `Ω̇`. (No dynamic reel:
    /// its runs carry no error.)
    pub fn carry<const SPINNING: bool>(
        &self,
        model: &Model,
        boundary: &LinkJacobian,
        (x_b, v_b, spin_rate): (&Vec3, &Vec3, Real),
        chain: &ChainFactor,
        residual: &mut [Vec3],
        (b, hg): (usize, Real),
    ) -> Real {
        chain.solve(b, residual);
        let Some(sc) = model.spacecraft.as_ref().filter(|_| SPINNING) else {
            return 0.0;
        };
        // Ω̇'s own right-hand side: the torque's rows by the boundary node's
        // position and velocity, and the control's by the spin rate
        let by_position = spin_acceleration_row(sc, &self.anchor, &boundary.wrt_position);
        let by_velocity = spin_acceleration_row(sc, &self.anchor, &boundary.wrt_velocity);
        let own = by_position.dot(x_b) + by_velocity.dot(v_b) + self.spin_own / hg * spin_rate;
        let q = &self.torque_row;
        let spin_accel =
            (q.dot(&residual[b]) + own) / (1.0 - self.spin_own - q.dot(&self.spin_column[b]));
        for (r, z) in residual[..=b].iter_mut().zip(&self.spin_column) {
            *r += z * spin_accel;
        }
        spin_accel
    }

    /// The updates of `Ω̇` and `φ̈` [rad/s²] of an iteration with a dynamic
    /// reel, from the chain's solve in `residual` (and in `spin_column`,
    /// when `SPINNING`, `K⁻¹` times `Ω̇`'s column), with `spin_residual` the
    /// iterate's `Ω̇` less the right-hand side's and `reel_residual` the
    /// right-hand side's `φ̈` less the iterate's; `residual` then holds the
    /// nodes' update. The Schur complement of the chain: with `ΔA = y +
    /// z_Ω·ΔΩ̇ + z_φ·Δφ̈`, `ΔΩ̇ − q_Ω·ΔA_b − (∂Ω̇/∂φ̈)·Δφ̈ = −spin_residual`
    /// and `Δφ̈ − q_φ·ΔA_b − (∂φ̈/∂φ̈)·Δφ̈ = φ̈_rhs − φ̈`.
    fn reel_update<const SPINNING: bool>(
        &self,
        b: usize,
        spin_residual: Real,
        reel_residual: Real,
        residual: &mut [Vec3],
    ) -> Unknowns {
        let r = &self.reel;
        let y = residual[b];
        let (z_reel, q_reel) = (r.column[b], r.row);
        let (spin_update, reel_update) = if SPINNING {
            let (z_spin, q_spin) = (self.spin_column[b], self.torque_row);
            let a11 = 1.0 - self.spin_own - q_spin.dot(&z_spin);
            let a12 = -(r.spin + q_spin.dot(&z_reel));
            let a21 = -q_reel.dot(&z_spin);
            let a22 = 1.0 - r.own - q_reel.dot(&z_reel);
            let r1 = q_spin.dot(&y) - spin_residual;
            let r2 = reel_residual + q_reel.dot(&y);
            let det = a11 * a22 - a12 * a21;
            ((r1 * a22 - a12 * r2) / det, (a11 * r2 - a21 * r1) / det)
        } else {
            let a22 = 1.0 - r.own - q_reel.dot(&z_reel);
            (0.0, (reel_residual + q_reel.dot(&y)) / a22)
        };
        for (i, residual) in residual[..=b].iter_mut().enumerate() {
            let mut delta = r.column[i] * reel_update;
            if SPINNING {
                delta += self.spin_column[i] * spin_update;
            }
            *residual += delta;
        }
        [spin_update, reel_update]
    }

    /// An update `updates` of the unknowns as a node's move [m] per
    /// `(hγ)²`, for Newton's convergence test beside the nodes' own moves
    /// (their tolerance is a length, `tolerance·L`): a dynamic reel's
    /// paid-out length, `R·|Δφ̈|` at the stage's `scalars`, and the spin
    /// rate's change `hγ·|ΔΩ̇|` [rad/s] as the same fraction of its scale
    /// `spin_rate` [rad/s] ([`ErrorScales::spin_rate_scale`](crate::integrate::ErrorScales::spin_rate_scale)) as a move of
    /// that fraction of `L`: the spin rate's local error is held beside the
    /// positions', and Ω̇'s update moves no node by much where `ρ·(hγ)²` is
    /// small.
    pub fn update_reach(
        model: &Model,
        scalars: &Scalars,
        updates: Unknowns,
        (hg, spin_rate): (Real, Real),
    ) -> Real {
        let [spin_update, reel_update] = updates;
        let mut reach: Real = 0.0;
        if model.bobbin.law.reel().is_some() {
            reach = model.winding.radius(scalars.reel().0) * reel_update.abs();
        }
        if spin_rate > 0.0 {
            reach = reach.max(spin_update.abs() * model.thread.length / (hg * spin_rate));
        }
        reach
    }

    /// The local error's filtering through the last iteration matrix, the
    /// boundary node `b`: with the scalars' embedded difference `error`, the
    /// nodes' position error at the boundary node `e_x_b` [m] and their
    /// `M·e_v + hγ·(∂F/∂x)·e_x` in `residual`, solves the chain (`residual`
    /// then holds `e′_v`) and a dynamic reel's angle and rate as one more
    /// position and velocity of that system. Returns the scalars' errors
    /// with the reel's filtered, `e′_φ = e_φ + hγ·e′_φ̇`, and the spin
    /// rate's through its own diagonal (a spin control's; else as it is).
    pub fn filter_error(
        &self,
        model: &Model,
        error: &Scalars,
        e_x_b: &Vec3,
        chain: &ChainFactor,
        residual: &mut [Vec3],
        (b, hg): (usize, Real),
    ) -> Scalars {
        // the spin rate's error through its own diagonal, `1 − hγ·∂Ω̇/∂Ω`
        // of a spin control (a stiff controller's decaying error is not the
        // step's); 1 without one
        let error = &if self.spin_own == 0.0 {
            *error
        } else {
            error.with_spin_rate(error.spin_rate() / (1.0 - self.spin_own))
        };
        if model.bobbin.law.reel().is_none() {
            chain.solve(b, residual);
            return *error;
        }
        let (mut angle_error, mut rate_error) = error.reel();
        let c = &self.reel.coupling;
        residual[b] += c.force_wrt_angle * (hg * angle_error);
        rate_error += hg * (c.reel_wrt_position.dot(e_x_b) + c.reel_wrt_angle * angle_error);
        chain.solve(b, residual);
        let r = &self.reel;
        let filtered =
            (rate_error + r.row.dot(&residual[b])) / (1.0 - r.own - r.row.dot(&r.column[b]));
        for (residual, z) in residual[..=b].iter_mut().zip(&r.column) {
            *residual += z * filtered;
        }
        angle_error += hg * filtered;
        error.with_reel((angle_error, filtered))
    }
}
