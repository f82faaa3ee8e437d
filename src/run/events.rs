//! The events of a run (MODEL.md §6, §7): a node's descent, where the
//! groups change and the velocity turn applies, a kink of the bobbin law,
//! and a dynamic reel reaching its next node's descent angle or the full
//! deployment. How they are found is [`Events`]' job; how the run steps to
//! them and settles the groups there is the simulation's, below.

use crate::integrate::{DescentEvents, StepFailure};
use crate::math::Real;
use crate::model::state::State;
use crate::model::{Model, VelocityTurn};
use crate::run::Termination;
use crate::run::simulation::Simulation;

/// How many steps a dynamic reel's exact event may be taken again to land
/// `φ` on its angle after the interpolant's estimate.
pub const EVENT_CORRECTIONS: u32 = 3;

/// What the run keeps of its events between steps.
#[derive(Debug, Clone)]
pub(super) struct Events {
    /// When the groups are re-decided.
    pub mode: DescentEvents,
    /// A dynamic reel's exact event reached the full deployment angle.
    pub deployed_at_event: bool,
    /// The state at a fixed step's start, for a dynamic reel's exact
    /// descents (the step is taken again to the event).
    event_start: Option<Box<State>>,
}

impl Events {
    /// The events of a run whose groups are re-decided per `mode`.
    pub fn new(mode: DescentEvents) -> Events {
        Events {
            mode,
            deployed_at_event: false,
            event_start: None,
        }
    }

    /// The time [s] of the next node's descent with `descended` nodes off,
    /// after `t` [s] by more than a rounding error; `None` when no node is
    /// left to leave (or the law has no time for its angle: a dynamic reel).
    pub fn next_descent_time(model: &Model, t: Real, descended: usize) -> Option<Real> {
        if descended >= model.max_descended() {
            return None;
        }
        let t_event = model
            .bobbin
            .law
            .time_of_angle(model.descent_angle(descended))?;
        (t_event > t * (1.0 + 1e-12) + Real::MIN_POSITIVE).then_some(t_event)
    }

    /// The angle [rad] of a dynamic reel's next event with exact descents:
    /// the next node's descent angle, or the full deployment's.
    pub fn next_reel_event_angle(&self, model: &Model, descended: usize) -> Option<Real> {
        if self.mode != DescentEvents::Exact || model.bobbin.law.reel().is_none() {
            return None;
        }
        if descended < model.max_descended() {
            Some(model.descent_angle(descended))
        } else {
            (!model.release && !self.deployed_at_event).then(|| model.full_deployment_angle())
        }
    }

    /// Where in the step from `t0` [s] (state `start`) to `t` (state `end`)
    /// a dynamic reel first reaches its next event angle: the time [s] at
    /// which the cubic Hermite interpolant of `φ` through both ends' `φ`
    /// and `φ̇` reaches it (bisection to round-off; the interpolant's error
    /// is `O(h⁴)`), or `None` when the step ends short of it.
    pub fn reel_event_time(
        &self,
        model: &Model,
        descended: usize,
        (t0, start): (Real, &State),
        (t, end): (Real, &State),
    ) -> Option<Real> {
        let angle = self.next_reel_event_angle(model, descended)?;
        let h = t - t0;
        let (p0, p1) = (start.reel_angle, end.reel_angle);
        // (a non-finite angle reaches no event: the state's check ends the run)
        if p1.is_nan() || p1 < angle || h <= 0.0 {
            return None;
        }
        if p0 >= angle {
            return Some(t0);
        }
        let (m0, m1) = (h * start.reel_rate, h * end.reel_rate);
        let cubic = |s: Real| {
            let (s2, s3) = (s * s, s * s * s);
            (2.0 * s3 - 3.0 * s2 + 1.0) * p0
                + (s3 - 2.0 * s2 + s) * m0
                + (3.0 * s2 - 2.0 * s3) * p1
                + (s3 - s2) * m1
        };
        let (mut below, mut above) = (0.0, 1.0);
        while above - below > Real::EPSILON {
            let mid = 0.5 * (below + above);
            if cubic(mid) < angle {
                below = mid;
            } else {
                above = mid;
            }
        }
        Some(t0 + above * h)
    }

    /// Whether a dynamic reel has paid the whole thread out of `state`,
    /// `φ ≥ (n − 1)·Δφ` or a step ended on that angle as an exact event (a
    /// released thread flies on to the end time).
    pub fn reel_paid_out(&self, model: &Model, state: &State) -> bool {
        model.bobbin.law.reel().is_some()
            && !model.release
            && (self.deployed_at_event || state.reel_angle >= model.full_deployment_angle())
    }

    /// After a step reached a dynamic reel's event with `descended` nodes
    /// off: the full deployment is booked (the descents are the groups' to
    /// settle).
    pub fn book_reel_event(&mut self, model: &Model, descended: usize) {
        if descended >= model.max_descended() {
            self.deployed_at_event = true;
        }
    }

    /// A dynamic reel turned back past the boundary node's descent angle
    /// (its link's rest length would be negative) at time `t` [s], as the
    /// run's end.
    pub fn reel_rewound(
        model: &Model,
        t: Real,
        state: &State,
        descended: usize,
    ) -> Option<Termination> {
        model.bobbin.law.reel()?;
        let descent_angle = model.descent_angle(descended - 1);
        let phi = state.reel_angle;
        (phi < descent_angle && !model.is_released(descended)).then_some(Termination::Rewound {
            t,
            phi,
            descent_angle,
        })
    }
}

impl Simulation<'_> {
    /// The angle [rad] of a dynamic reel's next event with exact descents.
    pub(super) fn next_reel_event_angle(&self) -> Option<Real> {
        self.events
            .next_reel_event_angle(self.model, self.descended)
    }

    /// Where in the step just taken from `t0` [s] (state `start`) to now a
    /// dynamic reel first reaches its next event angle
    /// ([`Events::reel_event_time`]).
    pub(super) fn reel_event_time(&self, start: &State, t0: Real) -> Option<Real> {
        self.events.reel_event_time(
            self.model,
            self.descended,
            (t0, start),
            (self.t, &self.state),
        )
    }

    /// Whether a dynamic reel has paid the whole thread out.
    pub(super) fn reel_paid_out(&self) -> bool {
        self.events.reel_paid_out(self.model, &self.state)
    }

    /// After a step reached a dynamic reel's event.
    pub(super) fn book_reel_event(&mut self) {
        self.events.book_reel_event(self.model, self.descended);
    }

    /// The time of the next node's descent after now.
    pub(super) fn next_descent_time(&self) -> Option<Real> {
        Events::next_descent_time(self.model, self.t, self.descended)
    }

    /// Advances to `t_next` [s]: one step with the groups frozen, then the
    /// groups re-decided at its end and the velocity turn applied to each
    /// node that left, in order (MODEL.md §6, §7). With exact descents the
    /// step is first split at every descent time it contains. Returns the
    /// number of nodes that left.
    ///
    /// `t_next` is passed in so that `t = k·h` is not accumulated by repeated
    /// addition.
    pub fn step_to(&mut self, t_next: Real) -> Result<usize, StepFailure> {
        let mut left = 0;
        if self.next_reel_event_angle().is_some() {
            // the step, then again to the event where it reached one
            let mut start = self
                .events
                .event_start
                .take()
                .unwrap_or_else(|| Box::new(self.state.clone()));
            while self.t < t_next && !self.reel_paid_out() {
                start.as_mut().clone_from(&self.state);
                let t0 = self.t;
                self.integrate_to(t_next)?;
                let Some(t_event) = self.reel_event_time(&start, t0) else {
                    break;
                };
                self.integrate_to_reel_event(&start, t0, t_event, t_next)?;
                self.book_reel_event();
                left += self.settle_groups(self.descended < self.model.max_descended());
            }
            self.events.event_start = Some(start);
            return Ok(left + self.settle_groups(false));
        }
        if self.events.mode == DescentEvents::Exact {
            while let Some(t_event) = self.next_descent_time()
                && t_event <= t_next
            {
                self.integrate_to(t_event)?;
                left += self.settle_groups(true);
            }
        }
        self.integrate_to(t_next)?;
        Ok(left + self.settle_groups(false))
    }

    /// Integrates again from `start` at `t0` [s] to where a dynamic reel
    /// reaches its next event angle: to `t_event` [s] (the step's
    /// interpolant's estimate), then to times corrected by Newton's method
    /// on the integrated `φ`, `δt = (angle − φ)/φ̇`, within `[t0, t_max]`,
    /// until `φ` lands on the angle to round-off or
    /// [`EVENT_CORRECTIONS`] more steps are spent (the energy a node
    /// joins with grows as the square of the miss). Returns the time reached.
    pub(super) fn integrate_to_reel_event(
        &mut self,
        start: &State,
        t0: Real,
        mut t_event: Real,
        t_max: Real,
    ) -> Result<Real, StepFailure> {
        let angle = self
            .next_reel_event_angle()
            .expect("a dynamic reel with exact events");
        for correction in 0..=EVENT_CORRECTIONS {
            self.state.clone_from(start);
            self.t = t0;
            self.integration.step_error = 0.0;
            self.integrate_to(t_event)?;
            let (phi, phi_dot) = (self.state.reel_angle, self.state.reel_rate);
            let miss = angle - phi;
            // (a non-finite miss or rate corrects nothing: the state's check
            // ends the run)
            if correction == EVENT_CORRECTIONS
                || !(miss.is_finite() && phi_dot.is_finite())
                || miss.abs() <= 4.0 * Real::EPSILON * angle.abs()
                || phi_dot <= 0.0
            {
                break;
            }
            let corrected = (t_event + miss / phi_dot).clamp(t0, t_max);
            if corrected == t_event {
                break;
            }
            t_event = corrected;
        }
        Ok(t_event)
    }

    /// Re-decides the groups at the current time and applies the velocity
    /// turn to each node that left; `at_event`: the time is the next node's
    /// descent time, so it leaves even where `φ(t*)` rounds below its
    /// descent angle. Returns the number of nodes that left.
    pub(super) fn settle_groups(&mut self, at_event: bool) -> usize {
        let model = self.model;
        let mut now = model.descended_since(self.descended, self.bobbin().0);
        if at_event {
            now = now.max(self.descended + 1);
        }
        let left = now.saturating_sub(self.descended);
        if left > 0 {
            self.descend(now);
        }
        left
    }

    /// Moves the boundary to `now` descended nodes, turning the velocities of
    /// the nodes that left and booking the ledgers' jumps.
    fn descend(&mut self, now: usize) {
        let model = self.model;
        let before = self
            .ledgers
            .balances(model, self.t, &self.state, self.descended);
        if model.thread.velocity_turn == VelocityTurn::Follow {
            for i in self.descended.max(1)..now {
                let previous = self.state.vel.get(i - 1);
                let previous_speed = previous.norm();
                if previous_speed > 0.0 {
                    let speed = self.state.vel.get(i).norm();
                    self.state.vel.set(i, previous * (speed / previous_speed));
                }
            }
        }
        self.stepper.nodes_left(self.descended..now);
        self.descended = now;
        let after = self.ledgers.balances(model, self.t, &self.state, now);
        self.ledgers.book_event(before, after);
    }
}
