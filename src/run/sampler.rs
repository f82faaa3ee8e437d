//! The sampler: which sample times a step reaches, and the samples the
//! observers are fed there. On a fixed plan the steps are cut to land on
//! the sample times and a sample is the step end's state; on an adaptive
//! plan the steps run past them and a sample is interpolated within the
//! step (MODEL.md §7's samples, between the step ends).

use crate::integrate::BobbinNodes;
use crate::math::{Isa, Real};
use crate::model::dynamics::{Accelerations, accelerations_of, spin_acceleration};
use crate::model::energy::{self, Work};
use crate::model::links::{BoundaryEnds, BoundaryLink, boundary_link, link_tension};
use crate::model::metrics;
use crate::model::state::{Components, Endpoint, State};
use crate::model::{Model, Spacecraft};
use crate::run::ledger::Ledgers;
use crate::run::{
    Diagnostics, ErrorFree, Observer, ObserverError, RunPlan, Sample, SampleClock, SpinDiagnostics,
    Termination,
};

/// One moment of a run as the sampler reads it: the state at time `t` [s]
/// with `descended` nodes off the bobbin, and the run's ledgers.
#[derive(Debug, Clone, Copy)]
pub(super) struct Moment<'a> {
    pub model: &'a Model,
    pub t: Real,
    pub state: &'a State,
    pub descended: usize,
    pub ledgers: &'a Ledgers,
}

impl Moment<'_> {
    /// The same moment with `state` at time `t` [s] (a sample within a step).
    fn with_state<'b>(&'b self, t: Real, state: &'b State) -> Moment<'b> {
        Moment { t, state, ..*self }
    }

    /// The bobbin angle `φ` [rad] and rate `φ̇` [rad/s].
    fn bobbin(&self) -> (Real, Real) {
        self.model.bobbin_at(self.t, self.state)
    }

    /// The boundary link.
    fn boundary_link(&self) -> BoundaryLink {
        let (phi, phi_dot) = self.bobbin();
        boundary_link(
            self.model,
            self.descended,
            phi,
            phi_dot,
            &BoundaryEnds::of_components(self.descended, &self.state.pos, &self.state.vel),
        )
    }

    /// The tensions [N] of the free nodes' links into `out`: the links
    /// before the boundary node, or all but the root's once every node is
    /// off (the root's link is the boundary one, gone).
    fn free_link_tensions(&self, out: &mut Vec<Real>) {
        let n = self.state.nodes();
        let free = if self.descended == n {
            n - 1
        } else {
            self.descended - 1
        };
        out.clear();
        out.extend(
            (0..free).map(|i| link_tension(self.model, i, &self.state.pos, &self.state.vel)),
        );
    }

    /// What the state less its carried error gives ([`State::error`]; none
    /// where it carries none), `Δυ` of the 0-based node `metrics_node`.
    fn error_free(&self, metrics_node: usize) -> Option<ErrorFree> {
        let error = self.state.error.as_deref()?;
        let delta_upsilon = (metrics_node < self.descended).then(|| {
            let node = self.state.pos.get(metrics_node) - error.pos[metrics_node];
            metrics::delta_upsilon(self.model, self.bobbin().0, &node).0
        });
        let spin_rate = (self.model.spacecraft.as_ref())
            .map(|_| self.state.spin_rate - error.scalars.spin_rate());
        Some(ErrorFree {
            delta_upsilon,
            spin_rate,
        })
    }

    /// The tensions and the body's torque (a step's end), into `out`.
    fn step_end_tensions(&self, out: &mut Tensions) {
        let link = self.boundary_link();
        out.boundary = link.tension;
        out.torque = self
            .model
            .spacecraft
            .as_ref()
            .map_or(0.0, |sc| body_torque(sc, &link));
        self.free_link_tensions(&mut out.links);
    }

    /// The diagnostics of the moment, `Δυ` of the 0-based node `metrics_node`.
    pub fn diagnostics(&self, metrics_node: usize) -> Diagnostics {
        let model = self.model;
        let (phi, _) = self.bobbin();
        let (delta_upsilon, lag) = if metrics_node < self.descended {
            let (angle, lag) =
                metrics::delta_upsilon(model, phi, &self.state.pos.get(metrics_node));
            (Some(angle), Some(lag))
        } else {
            (None, None)
        };
        let link = self.boundary_link();
        let deployed_length = model.paid_out(phi);
        let angular_momentum = self
            .ledgers
            .angular_momentum(model, self.state, self.descended);
        let spin = match (&model.spacecraft, angular_momentum) {
            (Some(sc), Some(am)) => Some(SpinDiagnostics {
                spin_rate: self.state.spin_rate,
                spin_angle: self.state.spin_angle,
                spin_rate_eq18: metrics::spin_rate_eq18(model, sc, am.initial, deployed_length),
                torque: body_torque(sc, &link),
                angular_momentum: am,
            }),
            _ => None,
        };
        Diagnostics {
            deployed_length,
            delta_upsilon,
            lag,
            boundary_tension: link.tension,
            max_offline: metrics::max_offline(model, self.state, self.descended),
            spin,
            energy: self
                .ledgers
                .energy_account(model, self.t, self.state, self.descended),
        }
    }
}

/// The blades' torque on the body (15) [N·m] from the boundary link `link`.
fn body_torque(sc: &Spacecraft, link: &BoundaryLink) -> Real {
    spin_acceleration(sc, link) * sc.inertia
}

/// The sample clock of a run and where the run is on it, with the
/// workspace of the samples it interpolates.
#[derive(Debug, Clone)]
pub(super) struct Sampler {
    clock: SampleClock,
    /// Whether the samples are interpolated within the steps (an adaptive
    /// plan), rather than landed on by cutting them.
    interpolating: bool,
    bobbin_nodes: BobbinNodes,
    /// The 0-based node whose `Δυ` is reported.
    metrics_node: usize,
    /// The clock's index of the next sample.
    next: u64,
    /// The time [s] of the last sample.
    last: Real,
    /// Whether the step's start is on the smooth motion (not the initial
    /// state, not just after a descent), so that the interpolant uses its
    /// accelerations.
    smooth_start: bool,
    /// The free nodes' link tensions at the last sample [N].
    link_tensions: Vec<Real>,
    /// The workspace of the samples between step ends.
    interpolation: Option<Box<Interpolation>>,
}

impl Sampler {
    /// The sampler of `plan` with the sample times of `clock`, for a run
    /// starting at `t_start` [s] on `model`.
    pub fn new(
        model: &Model,
        plan: &RunPlan,
        clock: &SampleClock,
        t_start: Real,
        bobbin_nodes: BobbinNodes,
        metrics_node: usize,
    ) -> Sampler {
        Sampler {
            clock: *clock,
            interpolating: plan.interpolates_samples(),
            bobbin_nodes,
            metrics_node,
            next: 1,
            last: t_start,
            smooth_start: false,
            link_tensions: Vec::with_capacity(model.nodes()),
            interpolation: None,
        }
    }

    /// Whether the samples are interpolated within the steps.
    pub fn interpolating(&self) -> bool {
        self.interpolating
    }

    /// The next sample time [s], the end of a step that lands on it.
    pub fn next_time(&self) -> Real {
        self.clock.time(self.next)
    }

    /// The sample of the run's start (step 0).
    pub fn start(
        &mut self,
        at: &Moment<'_>,
        observers: &mut [&mut dyn Observer],
    ) -> Option<Termination> {
        self.feed(at, 0, None, observers).err()
    }

    /// The samples within the step from `t0` [s] (state `start`) to `end`,
    /// interpolated, after `steps` steps.
    pub fn within_step(
        &mut self,
        start: &State,
        t0: Real,
        end: &Moment<'_>,
        steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Option<Termination> {
        while let sample_time = self.next_time()
            && sample_time < end.t
        {
            self.next += 1;
            self.last = sample_time;
            if let Err(failed) = self.between(start, t0, end, sample_time, steps, observers) {
                return Some(failed);
            }
        }
        None
    }

    /// The step just taken ended at a descent (`left > 0`) or a dynamic
    /// reel's event, or on the smooth motion: what the next step's start is.
    pub fn step_settled(&mut self, left: usize, reel_event: bool) {
        self.smooth_start = left == 0 && !reel_event;
    }

    /// The sample at the end of the step proposed to end at `t_next` [s]
    /// (where a dynamic reel paid out within it, the step's end is before
    /// it), where that is the next sample time.
    pub fn at_step_end(
        &mut self,
        t_next: Real,
        end: &Moment<'_>,
        steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Option<Termination> {
        let sample_time = self.next_time();
        if sample_time <= t_next && sample_time > self.last {
            self.next += 1;
            self.last = sample_time;
            return self.feed(end, steps, None, observers).err();
        }
        None
    }

    /// The last sample of a run that ends at this step (a dynamic reel's
    /// full deployment), unless the step's end was just sampled.
    pub fn at_run_end(
        &mut self,
        end: &Moment<'_>,
        steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Option<Termination> {
        if self.last < end.t {
            return self.feed(end, steps, None, observers).err();
        }
        None
    }

    /// Feeds the observers the sample of `at` after `steps` steps, with the
    /// sample's tensions (and the body's torque) `tensions` where given
    /// instead of the state's own.
    fn feed(
        &mut self,
        at: &Moment<'_>,
        steps: u64,
        tensions: Option<&Tensions>,
        observers: &mut [&mut dyn Observer],
    ) -> Result<(), Termination> {
        let mut diagnostics = at.diagnostics(self.metrics_node);
        match tensions {
            Some(given) => {
                diagnostics.boundary_tension = given.boundary;
                if let Some(spin) = &mut diagnostics.spin {
                    spin.torque = given.torque;
                }
                self.link_tensions.clone_from(&given.links);
            }
            None => at.free_link_tensions(&mut self.link_tensions),
        }
        let sample = Sample {
            error_free: at.error_free(self.metrics_node),
            t: at.t,
            step: steps,
            phi: at.bobbin().0,
            descended: at.descended,
            state: at.state,
            diagnostics: &diagnostics,
            link_tensions: &self.link_tensions,
        };
        observers
            .iter_mut()
            .try_for_each(|o| o.sample(&sample))
            .map_err(|e: ObserverError| Termination::ObserverFailed {
                t: at.t,
                message: e.to_string(),
            })
    }

    /// Feeds the observers the sample at `t_sample` [s], between the step's
    /// start `t0` (state `start`) and its end `end`, by the Hermite
    /// interpolant of the two states and their accelerations (the start's
    /// only on the smooth motion: not after a descent); the groups are
    /// those of the whole step (a step ends at a descent); the nodes on the
    /// bobbin at their law's place when [`BobbinNodes::Law`] holds. The
    /// tensions (and the body's torque) are the step ends' own, linear in
    /// time between them: the stiff links' stretch (1e-10 m at `c = 1e7`)
    /// is below the interpolant's error, and the tension of the interpolated
    /// positions would be noise (on paper-heliogyro with sdirk2, −1.32 to
    /// +0.18 N where RK4 samples −0.001 to 0.021 N).
    fn between(
        &mut self,
        start: &State,
        t0: Real,
        end: &Moment<'_>,
        t_sample: Real,
        steps: u64,
        observers: &mut [&mut dyn Observer],
    ) -> Result<(), Termination> {
        let mut between = self
            .interpolation
            .take()
            .unwrap_or_else(|| Box::new(Interpolation::new(start)));
        between.prepare(start, t0, end);
        between.interpolate(
            start,
            t0,
            end,
            t_sample,
            self.smooth_start,
            self.bobbin_nodes,
        );
        let Interpolation {
            state, tensions, ..
        } = &*between;
        let fed = self.feed(
            &end.with_state(t_sample, state),
            steps,
            Some(&tensions[2]),
            observers,
        );
        self.interpolation = Some(between);
        fed
    }
}

/// The workspace of the samples between step ends.
#[derive(Debug, Clone)]
struct Interpolation {
    /// The interpolated state.
    state: State,
    isa: Isa,
    /// The accelerations at the step's start and end.
    start: Accelerations,
    end: Accelerations,
    /// The start and end [s] of the step they are of.
    step: (Real, Real),
    /// The tensions at the step's start and end, and at the sample.
    tensions: [Tensions; 3],
    /// The energy account's power [W] at the step's start and end, and the
    /// forces' scratch (`run.energy_account`).
    power: (Work, Work),
    forces_scratch: Components,
}

impl Interpolation {
    /// A workspace for states shaped like `like`.
    fn new(like: &State) -> Interpolation {
        let n = like.nodes();
        Interpolation {
            state: like.clone(),
            isa: Isa::best(),
            start: Accelerations::new(n),
            end: Accelerations::new(n),
            step: (Real::NAN, Real::NAN),
            tensions: Default::default(),
            power: (Work::default(), Work::default()),
            forces_scratch: Components::zeros(n),
        }
    }

    /// The step ends' accelerations, tensions and power, for the step from
    /// `t0` [s] (state `start`) to `end`, unless they are of it already.
    fn prepare(&mut self, start: &State, t0: Real, end: &Moment<'_>) {
        if self.step == (t0, end.t) {
            return;
        }
        let model = end.model;
        self.step = (t0, end.t);
        let [start_tensions, end_tensions, _] = &mut self.tensions;
        end.with_state(t0, start).step_end_tensions(start_tensions);
        end.step_end_tensions(end_tensions);
        accelerations_of(self.isa, model, t0, end.descended, start, &mut self.start);
        accelerations_of(
            self.isa,
            model,
            end.t,
            end.descended,
            end.state,
            &mut self.end,
        );
        if model.energy_account {
            let scratch = &mut self.forces_scratch;
            let mut power = |t: Real, state: &State| {
                energy::power(
                    model,
                    t,
                    model.bobbin_at(t, state),
                    end.descended,
                    &state.pos,
                    &state.vel,
                    &state.scalars(),
                    scratch,
                )
            };
            self.power = (power(t0, start), power(end.t, end.state));
        }
    }

    /// The state, its work and its tensions at `t_sample` [s] within the
    /// prepared step from `t0` (state `start`) to `end`.
    fn interpolate(
        &mut self,
        start: &State,
        t0: Real,
        end: &Moment<'_>,
        t_sample: Real,
        smooth_start: bool,
        bobbin_nodes: BobbinNodes,
    ) {
        let model = end.model;
        let h = end.t - t0;
        let s = (t_sample - t0) / h;
        // after a descent (or at the start) the state is off the slow
        // manifold: the stiff links' accelerations there are not those of
        // the step's smooth motion, which the interpolant then does without
        self.state.interpolate(
            Endpoint {
                state: start,
                acc: smooth_start.then_some(&self.start),
            },
            Endpoint {
                state: end.state,
                acc: Some(&self.end),
            },
            (h, s),
            match bobbin_nodes {
                BobbinNodes::Law => end.descended,
                BobbinNodes::Integrated => model.nodes(),
            },
        );
        if bobbin_nodes == BobbinNodes::Law {
            let bobbin = model.bobbin_at(t_sample, &self.state);
            let state = &mut self.state;
            model.place_wound(end.descended, bobbin, &mut state.pos, &mut state.vel);
        }
        // an integral by the cubic through its values and its rates at both ends
        let cubic = |w0: Real, p0: Real, w1: Real, p1: Real| {
            let s2 = s * s;
            let s3 = s2 * s;
            (2.0 * s3 - 3.0 * s2 + 1.0) * w0
                + (s3 - 2.0 * s2 + s) * h * p0
                + (3.0 * s2 - 2.0 * s3) * w1
                + (s3 - s2) * h * p1
        };
        if model
            .spacecraft
            .as_ref()
            .is_some_and(|sc| sc.torque.is_some())
        {
            let m0 = model.control_torque_at(t0, &start.scalars());
            let m1 = model.control_torque_at(end.t, &end.state.scalars());
            self.state.control_impulse =
                cubic(start.control_impulse, m0, end.state.control_impulse, m1);
        }
        if model.energy_account {
            // the work by its power at both ends
            let (p0, p1) = self.power;
            let (w0, w1) = (start.work, end.state.work);
            self.state.work = Work {
                drive: cubic(w0.drive, p0.drive, w1.drive, p1.drive),
                damping: cubic(w0.damping, p0.damping, w1.damping, p1.damping),
                forces: cubic(w0.forces, p0.forces, w1.forces, p1.forces),
            };
        }
        let [start_tensions, end_tensions, sampled_tensions] = &mut self.tensions;
        let linear = |a: Real, b: Real| a + (b - a) * s;
        sampled_tensions.boundary = linear(start_tensions.boundary, end_tensions.boundary);
        sampled_tensions.torque = linear(start_tensions.torque, end_tensions.torque);
        sampled_tensions.links.clear();
        sampled_tensions.links.extend(
            start_tensions
                .links
                .iter()
                .zip(&end_tensions.links)
                .map(|(&a, &b)| linear(a, b)),
        );
    }
}

/// The tensions a sample reports: the boundary link's [N], the body's
/// torque from it [N·m] (0 without a spacecraft), the free nodes' links [N].
#[derive(Debug, Clone, Default)]
struct Tensions {
    boundary: Real,
    torque: Real,
    links: Vec<Real>,
}
