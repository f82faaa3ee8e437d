//! Classic fourth-order Runge–Kutta with a fixed step (MODEL.md §7), written for
//! the second-order system `ẋ = v, v̇ = a(t, x, v)` so that no position
//! derivative is ever copied. The groups are frozen during a step.

use crate::math::{Real, Vec3};
use crate::model::Model;
use crate::model::dynamics::accelerations;
use crate::model::state::{Rates, State};

/// Preallocated workspace of the RK4 stepper; one per run.
#[derive(Debug, Clone)]
pub struct Rk4 {
    stage: State,
    rates: Rates,
    sum_vel: Vec<Vec3>,
    sum_acc: Vec<Vec3>,
    sum_spin_rate: Real,
    sum_spin_accel: Real,
}

impl Rk4 {
    /// A workspace for states shaped like `like`.
    pub fn new(like: &State) -> Rk4 {
        let n = like.pos.len();
        Rk4 {
            stage: like.zeros_like(),
            rates: Rates::new(n),
            sum_vel: vec![Vec3::zeros(); n],
            sum_acc: vec![Vec3::zeros(); n],
            sum_spin_rate: 0.0,
            sum_spin_accel: 0.0,
        }
    }

    /// Advances `state` from `t` to `t + h` [s] with `descended` nodes off the bobbin.
    ///
    /// `SPINNING` must equal `model.spacecraft.is_some()` (see [`accelerations`]).
    pub fn step<const SPINNING: bool>(
        &mut self,
        model: &Model,
        t: Real,
        h: Real,
        descended: usize,
        state: &mut State,
    ) {
        let half = 0.5 * h;
        accelerations::<SPINNING>(
            model,
            t,
            descended,
            &state.pos,
            &state.vel,
            state.spin_rate,
            &mut self.rates,
        );
        self.absorb::<true>(state, 1.0, half);
        for (weight, dt, t_stage) in [(2.0, half, t + half), (2.0, h, t + half)] {
            accelerations::<SPINNING>(
                model,
                t_stage,
                descended,
                &self.stage.pos,
                &self.stage.vel,
                self.stage.spin_rate,
                &mut self.rates,
            );
            self.absorb::<false>(state, weight, dt);
        }
        accelerations::<SPINNING>(
            model,
            t + h,
            descended,
            &self.stage.pos,
            &self.stage.vel,
            self.stage.spin_rate,
            &mut self.rates,
        );
        let sixth = h / 6.0;
        let stage_vel = &self.stage.vel;
        let acc = &self.rates.acc;
        for i in 0..state.pos.len() {
            state.pos[i] += sixth * (self.sum_vel[i] + stage_vel[i]);
            state.vel[i] += sixth * (self.sum_acc[i] + acc[i]);
        }
        state.spin_angle += sixth * (self.sum_spin_rate + self.stage.spin_rate);
        state.spin_rate += sixth * (self.sum_spin_accel + self.rates.spin_accel);
    }

    /// Adds the stage just evaluated (velocity: `state`'s on the first stage,
    /// the stage's afterwards; acceleration: `self.rates`) to the weighted sums
    /// with `weight`, and forms the next stage at `state + dt·(that stage)`.
    #[inline(always)]
    fn absorb<const FIRST: bool>(&mut self, state: &State, weight: Real, dt: Real) {
        let n = state.pos.len();
        let stage = &mut self.stage;
        let acc = &self.rates.acc[..n];
        let (sum_vel, sum_acc) = (&mut self.sum_vel[..n], &mut self.sum_acc[..n]);
        let (x, v) = (&state.pos[..n], &state.vel[..n]);
        let (stage_pos, stage_vel) = (&mut stage.pos[..n], &mut stage.vel[..n]);
        for i in 0..n {
            let sv = if FIRST { v[i] } else { stage_vel[i] };
            let a = acc[i];
            if FIRST {
                sum_vel[i] = sv;
                sum_acc[i] = a;
            } else {
                sum_vel[i] += weight * sv;
                sum_acc[i] += weight * a;
            }
            stage_pos[i] = x[i] + dt * sv;
            stage_vel[i] = v[i] + dt * a;
        }
        let spin_rate = if FIRST {
            state.spin_rate
        } else {
            stage.spin_rate
        };
        let spin_accel = self.rates.spin_accel;
        if FIRST {
            self.sum_spin_rate = spin_rate;
            self.sum_spin_accel = spin_accel;
        } else {
            self.sum_spin_rate += weight * spin_rate;
            self.sum_spin_accel += weight * spin_accel;
        }
        stage.spin_angle = state.spin_angle + dt * spin_rate;
        stage.spin_rate = state.spin_rate + dt * spin_accel;
    }
}
