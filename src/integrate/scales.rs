//! The scales of an adaptive step's local error estimate: what each part of
//! the state is held to, relative to `integrator.tolerance`.

use crate::integrate::ErrorNorm;
use crate::math::{Real, Vec3};
use crate::model::Model;
use crate::model::metrics;
use crate::model::state::{Scalars, State};

/// How much larger a run's global error comes out than the local error its
/// steps are held to: `integrator.tolerance` states the global error (Δυ's
/// RMS error in rad), and each step's local error is held to
/// `tolerance / LOCAL_ERROR_DIVISOR` of the scales. On the paper-stiffness
/// study (c = 1e9) Δυ's RMS error was 99 to 118 × the local tolerance for
/// sdirk2 and 92 to 266 × for sdirk3 where the tolerance sets the steps
/// (local tolerances 1e-6 to 1e-10), and 4 to 53 × at the loose end, where the scene's
/// own limits (a quarter turn a step, a restart at each descent) set them.
pub const LOCAL_ERROR_DIVISOR: Real = 100.0;

/// The scales of a local error estimate: a component's error counts against
/// `tolerance / LOCAL_ERROR_DIVISOR · max(scale, |y|)` (relative, with an
/// absolute floor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorScales {
    /// `integrator.tolerance`: the global error asked of the run (relative).
    pub tolerance: Real,
    /// The local error each step is held to (relative):
    /// `tolerance / LOCAL_ERROR_DIVISOR`.
    pub local_tolerance: Real,
    /// Position floor [m].
    pub position: Real,
    /// Spin-rate floor [rad/s].
    pub spin_rate: Real,
    /// A dynamic reel's angle floor [rad] (0 under a prescribed law: the
    /// angle is not integrated).
    pub reel_angle: Real,
    /// What is held besides the positions (with a spacecraft).
    pub norm: ErrorNorm,
}

impl ErrorScales {
    /// The scales of `integrator.tolerance` on `model`: positions by the
    /// thread's length `L`, the spin rate by `|Ω0|` (by the rate that moves
    /// the tip by `L` a second when `Ω0 = 0`), a dynamic reel's angle by
    /// the turn that pays `L` out at the outer radius, `L/R`; `norm` as given.
    pub fn of(model: &Model, tolerance: Real, norm: ErrorNorm) -> ErrorScales {
        let length = model.thread.length;
        ErrorScales {
            tolerance,
            local_tolerance: tolerance / LOCAL_ERROR_DIVISOR,
            position: length,
            spin_rate: Self::spin_rate_scale(model),
            reel_angle: model
                .bobbin
                .law
                .reel()
                .map_or(0.0, |_| length / model.winding.outer_radius),
            norm,
        }
    }

    /// The spin rate's scale [rad/s]: `|Ω0|`, or where `Ω0 = 0` the rate
    /// that moves the tip by `L` a second; 0 without a spacecraft.
    pub fn spin_rate_scale(model: &Model) -> Real {
        let length = model.thread.length;
        model.spacecraft.as_ref().map_or(0.0, |sc| {
            if sc.spin_rate != 0.0 {
                sc.spin_rate.abs()
            } else {
                length / (sc.hub_offset + length)
            }
        })
    }

    /// The same scales at a tolerance `divisor` times tighter. The local
    /// tolerance is divided too, after the hundred (so the default's
    /// companion holds 1e-4 / 100 / 10 = 1e-7, bitwise the 1e-6 / 10 it held
    /// when the tolerance was the local error).
    pub fn tighter(self, divisor: Real) -> ErrorScales {
        ErrorScales {
            tolerance: self.tolerance / divisor,
            local_tolerance: self.local_tolerance / divisor,
            ..self
        }
    }
}

impl ErrorScales {
    /// The largest of the held scalars' local errors `error` (a dynamic
    /// reel's angle, the spin rate), each against `local·max(scale, |y|)`
    /// with `y` of the step's result `state`; 0 where none is held.
    pub fn scalar_error(&self, error: &Scalars, state: &State) -> Real {
        let tolerance = self.local_tolerance;
        let mut worst: Real = 0.0;
        if self.reel_angle > 0.0 {
            worst = worst.max(
                error.reel().0.abs() / (tolerance * self.reel_angle.max(state.reel_angle.abs())),
            );
        }
        if self.spin_rate > 0.0 {
            worst = worst.max(
                error.spin_rate().abs() / (tolerance * self.spin_rate.max(state.spin_rate.abs())),
            );
        }
        worst
    }

    /// With [`ErrorNorm::ThreadAngularMomentum`] and a spacecraft: the local
    /// error of the blades' angular momentum about the spin axis, linearised
    /// in the first `nodes` nodes' errors `(e_x, e_v)` [m, m/s] at the step's
    /// result `state`, against `local·(J·|Ω| + N·Σ m|ρ||u|)` (at least
    /// `local·J` times the spin rate's scale: a scene whose `H` is 0, no
    /// spin, is not held to 0).
    pub fn angular_momentum_error(
        &self,
        model: &Model,
        state: &State,
        errors: (&[Vec3], &[Vec3]),
        nodes: usize,
    ) -> Option<Real> {
        let (ErrorNorm::ThreadAngularMomentum, Some(sc)) = (self.norm, &model.spacecraft) else {
            return None;
        };
        let (change, scale) =
            metrics::thread_angular_momentum_change(model, sc, state, errors, nodes);
        let floor = sc.inertia * self.spin_rate;
        Some(change.abs() / (self.local_tolerance * scale.max(floor)))
    }
}
