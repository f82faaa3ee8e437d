//! Classic fourth-order Runge–Kutta with a fixed step (MODEL.md §7), written for
//! the second-order system `ẋ = v, v̇ = a(t, x, v)` so that no position
//! derivative is ever copied. The groups are frozen during a step.
//!
//! The stages are held component by component ([`Components`]), the layout
//! of the state and the one the right-hand side streams: every loop runs
//! over contiguous arrays without a branch. The bobbin's phase is evaluated once per
//! distinct time (three per step: the two middle stages share one).

use crate::math::{Isa, Real};
use crate::model::Model;
use crate::model::dynamics::{Accelerations, BobbinPhase, accelerations};
use crate::model::energy::{self, Work};
use crate::model::state::{Components, State};

/// Preallocated workspace of the RK4 stepper; one per run.
#[derive(Debug, Clone)]
pub struct Rk4 {
    /// The stage being evaluated.
    stage_pos: Components,
    stage_vel: Components,
    stage_spin_rate: Real,
    /// A dynamic reel's `φ`, `φ̇` at the stage.
    stage_reel: (Real, Real),
    /// The weighted sums of the stages' velocities and accelerations.
    sum_vel: Components,
    sum_acc: Components,
    sum_spin_rate: Real,
    sum_spin_accel: Real,
    /// The weighted sums of a dynamic reel's stage rates and accelerations.
    sum_reel: (Real, Real),
    rates: Accelerations,
    /// The weighted sum of the stages' power of the energy account's work
    /// [W], and the forces' scratch.
    sum_power: Work,
    forces_scratch: Components,
    isa: Isa,
}

/// `sum ← v` (the first stage) or `sum ← sum + weight·v`; the next stage
/// `next = start + dt·v`, over every component of every node at once.
#[inline(always)]
fn absorb<const FIRST: bool>(
    sum: &mut [Real],
    next: &mut [Real],
    start: &[Real],
    value: &[Real],
    weight: Real,
    dt: Real,
) {
    let n = sum.len();
    let (next, start, value) = (&mut next[..n], &start[..n], &value[..n]);
    for i in 0..n {
        let v = value[i];
        sum[i] = if FIRST { v } else { sum[i] + weight * v };
        next[i] = start[i] + dt * v;
    }
}

impl Rk4 {
    /// A workspace for states shaped like `like`.
    pub fn new(like: &State) -> Rk4 {
        let n = like.nodes();
        Rk4 {
            stage_pos: Components::zeros(n),
            stage_vel: Components::zeros(n),
            stage_spin_rate: 0.0,
            stage_reel: (0.0, 0.0),
            sum_vel: Components::zeros(n),
            sum_acc: Components::zeros(n),
            sum_spin_rate: 0.0,
            sum_spin_accel: 0.0,
            sum_reel: (0.0, 0.0),
            rates: Accelerations::new(n),
            sum_power: Work::default(),
            forces_scratch: Components::zeros(n),
            isa: Isa::best(),
        }
    }

    /// The same workspace, its loops run with the instructions of `isa`.
    pub fn with_isa(self, isa: Isa) -> Rk4 {
        Rk4 { isa, ..self }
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
        #[cfg(target_arch = "x86_64")]
        if self.isa.avx() {
            // SAFETY: an `Isa` with AVX is only made where the machine has it.
            unsafe { self.step_avx::<SPINNING>(model, t, h, descended, state) };
            return;
        }
        self.step_with::<SPINNING>(model, t, h, descended, state);
    }

    /// [`step`](Self::step) compiled with AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn step_avx<const SPINNING: bool>(
        &mut self,
        model: &Model,
        t: Real,
        h: Real,
        descended: usize,
        state: &mut State,
    ) {
        self.step_with::<SPINNING>(model, t, h, descended, state);
    }

    /// The body of [`step`](Self::step), inlined into each instruction set's copy.
    #[inline(always)]
    fn step_with<const SPINNING: bool>(
        &mut self,
        model: &Model,
        t: Real,
        h: Real,
        descended: usize,
        state: &mut State,
    ) {
        let half = 0.5 * h;
        // a dynamic reel's phase is each stage's own
        let reel = model.bobbin.law.reel().is_some();
        let stage_phase = |at: &BobbinPhase, (phi, phi_dot): (Real, Real)| {
            if reel {
                BobbinPhase::of_reel(phi, phi_dot)
            } else {
                *at
            }
        };
        let phases = [
            BobbinPhase::of(model, t, (state.reel_angle, state.reel_rate)),
            BobbinPhase::at(model, t + half),
            BobbinPhase::at(model, t + h),
        ];
        accelerations::<SPINNING>(
            self.isa,
            model,
            t,
            &phases[0],
            descended,
            &state.pos,
            &state.vel,
            state.spin_rate,
            &mut self.rates,
        );
        if model.energy_account {
            self.sum_power = energy::power(
                model,
                t,
                phases[0].angle_and_rate(),
                descended,
                &state.pos,
                &state.vel,
                state.spin_rate,
                &mut self.forces_scratch,
            );
        }
        self.absorb::<true>(state, 1.0, half);
        for (weight, dt) in [(2.0, half), (2.0, h)] {
            let phase = stage_phase(&phases[1], self.stage_reel);
            accelerations::<SPINNING>(
                self.isa,
                model,
                t + half,
                &phase,
                descended,
                &self.stage_pos,
                &self.stage_vel,
                self.stage_spin_rate,
                &mut self.rates,
            );
            if model.energy_account {
                self.add_stage_power(model, t + half, &phase, descended, weight);
            }
            self.absorb::<false>(state, weight, dt);
        }
        let phase = stage_phase(&phases[2], self.stage_reel);
        accelerations::<SPINNING>(
            self.isa,
            model,
            t + h,
            &phase,
            descended,
            &self.stage_pos,
            &self.stage_vel,
            self.stage_spin_rate,
            &mut self.rates,
        );
        if model.energy_account {
            self.add_stage_power(model, t + h, &phase, descended, 1.0);
            state.work = state.work.add(h / 6.0, &self.sum_power);
        }
        let sixth = h / 6.0;
        for (out, sum, last) in [
            (
                state.pos.all_mut(),
                self.sum_vel.all(),
                self.stage_vel.all(),
            ),
            (
                state.vel.all_mut(),
                self.sum_acc.all(),
                self.rates.acc.all(),
            ),
        ] {
            let n = out.len();
            let (sum, last) = (&sum[..n], &last[..n]);
            for i in 0..n {
                out[i] += sixth * (sum[i] + last[i]);
            }
        }
        state.spin_angle += sixth * (self.sum_spin_rate + self.stage_spin_rate);
        state.spin_rate += sixth * (self.sum_spin_accel + self.rates.spin_accel);
        state.reel_angle += sixth * (self.sum_reel.0 + self.stage_reel.1);
        state.reel_rate += sixth * (self.sum_reel.1 + self.rates.reel_accel);
    }

    /// Adds `weight` times the power of the energy account's work at the
    /// stage (time `t` [s], the bobbin at `phase`) to its weighted sum.
    fn add_stage_power(
        &mut self,
        model: &Model,
        t: Real,
        phase: &BobbinPhase,
        descended: usize,
        weight: Real,
    ) {
        let power = energy::power(
            model,
            t,
            phase.angle_and_rate(),
            descended,
            &self.stage_pos,
            &self.stage_vel,
            self.stage_spin_rate,
            &mut self.forces_scratch,
        );
        self.sum_power = self.sum_power.add(weight, &power);
    }

    /// Adds the stage just evaluated (velocity: the step's start on the first
    /// stage, the stage's afterwards; acceleration: `self.rates`) to the
    /// weighted sums with `weight`, and forms the next stage at
    /// `start + dt·(that stage)`.
    #[inline(always)]
    fn absorb<const FIRST: bool>(&mut self, state: &State, weight: Real, dt: Real) {
        // the positions first: they need this stage's velocities, which the
        // velocity update overwrites
        let velocity = if FIRST { &state.vel } else { &self.stage_vel };
        absorb::<FIRST>(
            self.sum_vel.all_mut(),
            self.stage_pos.all_mut(),
            state.pos.all(),
            velocity.all(),
            weight,
            dt,
        );
        absorb::<FIRST>(
            self.sum_acc.all_mut(),
            self.stage_vel.all_mut(),
            state.vel.all(),
            self.rates.acc.all(),
            weight,
            dt,
        );
        let spin_rate = if FIRST {
            state.spin_rate
        } else {
            self.stage_spin_rate
        };
        let spin_accel = self.rates.spin_accel;
        if FIRST {
            self.sum_spin_rate = spin_rate;
            self.sum_spin_accel = spin_accel;
        } else {
            self.sum_spin_rate += weight * spin_rate;
            self.sum_spin_accel += weight * spin_accel;
        }
        self.stage_spin_rate = state.spin_rate + dt * spin_accel;
        let (reel_rate, reel_accel) = if FIRST {
            (state.reel_rate, self.rates.reel_accel)
        } else {
            (self.stage_reel.1, self.rates.reel_accel)
        };
        self.sum_reel = if FIRST {
            (reel_rate, reel_accel)
        } else {
            (
                self.sum_reel.0 + weight * reel_rate,
                self.sum_reel.1 + weight * reel_accel,
            )
        };
        self.stage_reel = (
            state.reel_angle + dt * reel_rate,
            state.reel_rate + dt * reel_accel,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::cases;
    use crate::model::stability::StabilityBounds;

    /// `steps` RK4 steps of `model` from its free-unwind state at `t0`, with
    /// the loops compiled for `isa`.
    fn stepped(model: &Model, isa: Isa, t0: Real, steps: u32) -> State {
        let h = StabilityBounds::of(model).auto_step(0.01);
        let mut state = cases::free_unwind_state(model, t0);
        let descended = model.descended_at(model.bobbin.law.kinematics(t0).phi);
        let mut rk4 = Rk4::new(&state).with_isa(isa);
        for k in 0..steps {
            let t = t0 + Real::from(k) * h;
            if model.spacecraft.is_some() {
                rk4.step::<true>(model, t, h, descended, &mut state);
            } else {
                rk4.step::<false>(model, t, h, descended, &mut state);
            }
        }
        state
    }

    #[test]
    fn every_instruction_set_gives_the_same_steps_bitwise() {
        let best = Isa::best();
        if best == Isa::BASELINE {
            eprintln!(
                "this machine has no wider instructions than the baseline: nothing to compare"
            );
        }
        for nodes in [2, 3, 7, 20, 41] {
            let mut model = cases::heliogyro(1.0, nodes, 1e5, 1e-3);
            let t0 = 0.6 * model.full_deployment_time().unwrap();
            let spinning = stepped(&model, best, t0, 500);
            assert_eq!(
                spinning,
                stepped(&model, Isa::BASELINE, t0, 500),
                "n = {nodes}"
            );
            model.spacecraft = None;
            let fixed = stepped(&model, best, t0, 500);
            assert_eq!(
                fixed,
                stepped(&model, Isa::BASELINE, t0, 500),
                "n = {nodes}, fixed frame"
            );
            assert!(fixed.first_non_finite().is_none());
        }
    }
}
