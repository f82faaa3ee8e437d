//! Fixed-step integrators of the whole state (MODEL.md §7): the paper's
//! classic RK4 and a stiff-capable SDIRK. The groups are frozen during a step.

mod rk4;
mod sdirk;

pub use rk4::Rk4;
pub use sdirk::{NewtonFailure, NewtonSettings, NewtonStats, Sdirk2};

use crate::dynamics::State;
use crate::math::Real;
use crate::model::Model;

/// The integration method of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Classic RK4, explicit; stable while `h` is under the chain's bound (∝ 1/√c).
    Rk4,
    /// Two-stage L-stable SDIRK of order 2 with Newton's method on the
    /// block-tridiagonal chain; no stability bound on `h`.
    Sdirk2(NewtonSettings),
}

impl Method {
    /// The scenario name of the method.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Rk4 => "rk4",
            Method::Sdirk2(_) => "sdirk2",
        }
    }
}

/// A method's workspace.
#[derive(Debug, Clone)]
pub enum Stepper {
    Rk4(Rk4),
    Sdirk2(Box<Sdirk2>),
}

impl Stepper {
    /// The workspace of `method` for states shaped like `like`.
    pub fn new(method: &Method, like: &State) -> Stepper {
        match method {
            Method::Rk4 => Stepper::Rk4(Rk4::new(like)),
            Method::Sdirk2(settings) => Stepper::Sdirk2(Box::new(Sdirk2::new(like, *settings))),
        }
    }

    /// Advances `state` from `t` to `t + h` [s] with `descended` nodes off the
    /// bobbin. Only an implicit method can fail (its iteration did not converge).
    #[inline]
    pub fn step(
        &mut self,
        model: &Model,
        t: Real,
        h: Real,
        descended: usize,
        state: &mut State,
    ) -> Result<(), NewtonFailure> {
        match (self, model.spacecraft.is_some()) {
            (Stepper::Rk4(s), true) => {
                s.step::<true>(model, t, h, descended, state);
                Ok(())
            }
            (Stepper::Rk4(s), false) => {
                s.step::<false>(model, t, h, descended, state);
                Ok(())
            }
            (Stepper::Sdirk2(s), true) => s.step::<true>(model, t, h, descended, state),
            (Stepper::Sdirk2(s), false) => s.step::<false>(model, t, h, descended, state),
        }
    }

    /// The Newton counts, for an implicit method.
    pub fn newton_stats(&self) -> Option<NewtonStats> {
        match self {
            Stepper::Rk4(_) => None,
            Stepper::Sdirk2(s) => Some(s.stats()),
        }
    }
}
