//! The run loop: RK4 integration of the RNEA forward dynamics, capture and fuel burn, one
//! [`SimOutput`] per output instant, and [`simulate_to_dir`] writing the three run files.

use crate::capture::capture;
use crate::dynamics::{
    forward_dynamics, kinetic_energy, momentum, rk4_step, DynamicsError, Momentum, Robot, State,
};
use crate::forcing::ForceSchedule;
use crate::scenario::{CaptureEvent, ForceHold, FuelBurn, Scenario};
use crate::sensors::Sensors;
use crate::truth::{Truth, TruthWriter};
use shared_types::{Sample, SampleLogWriter};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// What one output instant yields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOutput {
    /// the measured sample (noise on positions, rates and accelerations; commanded forces)
    pub sample: Sample,
    /// the true IPs of every body and the noise-free sample
    pub truth: Truth,
}

/// Failure while simulating.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("scenario {name}: {source}")]
    Dynamics { name: String, source: DynamicsError },
}

/// Steps the scenario and yields one [`SimOutput`] per output row (first at t = 0).
#[derive(Debug, Clone)]
pub struct Simulator {
    name: String,
    h: f64,
    output_rate: f64,
    steps_per_output: u64,
    n_outputs: u64,
    forces: ForceSchedule,
    force_hold: Option<ForceHold>,
    fuel_burn: Option<FuelBurn>,
    capture: Option<CaptureEvent>,
    /// base mass and izz at t = 0 (start of any fuel-burn ramp)
    base0: (f64, f64),
    /// the true robot, without the fuel-burn ramp (lumped outmost link after capture)
    robot: Robot,
    captured: bool,
    with_gripper: bool,
    state: State,
    step: u64,
    next_row: u64,
    sensors: Sensors,
    failed: bool,
}

impl Simulator {
    pub fn new(s: &Scenario) -> Result<Simulator, SimError> {
        let robot = Robot::from_model(&s.robot);
        let sim = Simulator {
            name: s.name.clone(),
            h: s.rk4_step,
            output_rate: s.output_rate,
            steps_per_output: s.steps_per_output,
            n_outputs: s.n_outputs,
            forces: s.forces.clone(),
            force_hold: s.force_hold,
            fuel_burn: s.fuel_burn,
            capture: s.capture,
            base0: (robot.mass[0], robot.izz[0]),
            robot,
            captured: false,
            with_gripper: s.capture.is_some(),
            state: State {
                q: s.initial_q,
                dq: s.initial_dq,
                work: 0.0,
            },
            step: 0,
            next_row: 0,
            sensors: Sensors::new(s.noise),
            failed: false,
        };
        // The initial state must be integrable.
        let r = sim.robot_at(0.0);
        forward_dynamics(&r, &sim.state.q, &sim.state.dq, &sim.forces.at(0.0), 0.0)
            .map_err(|e| sim.err(e))?;
        Ok(sim)
    }

    fn err(&self, source: DynamicsError) -> SimError {
        SimError::Dynamics {
            name: self.name.clone(),
            source,
        }
    }

    /// The true robot at `t` (fuel-burn ramp applied to the base).
    pub fn robot_at(&self, t: f64) -> Robot {
        robot_at(&self.robot, self.fuel_burn.as_ref(), self.base0, t)
    }

    /// Current integrator state (q, dq, work of the generalized forces).
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Whether the gripper has closed.
    pub fn captured(&self) -> bool {
        self.captured
    }

    /// Number of output rows the run yields.
    pub fn n_outputs(&self) -> u64 {
        self.n_outputs
    }

    /// Momentum of the robot now (about the inertial origin).
    pub fn momentum(&self) -> Momentum {
        let t = self.step as f64 * self.h;
        momentum(&self.robot_at(t), &self.state.q, &self.state.dq)
    }

    /// Kinetic energy of the robot now.
    pub fn kinetic_energy(&self) -> f64 {
        let t = self.step as f64 * self.h;
        kinetic_energy(&self.robot_at(t), &self.state.q, &self.state.dq)
    }

    fn maybe_capture(&mut self) -> Result<(), SimError> {
        let Some(c) = self.capture else { return Ok(()) };
        if self.captured || self.step != c.step {
            return Ok(());
        }
        let t = self.step as f64 * self.h;
        let before = self.robot_at(t);
        let (_, dq) = capture(&before, &c.payload, &self.state.q, &self.state.dq, t)
            .map_err(|e| self.err(e))?;
        self.robot = crate::capture::lumped_robot(&self.robot, &c.payload);
        self.state.dq = dq;
        self.captured = true;
        Ok(())
    }

    /// The forces applied over the RK4 step `step`: with a zero-order hold, the value of the
    /// instant that started the step's hold, for every stage of the step; without, None (the
    /// stages evaluate the smooth forces at their own times).
    pub fn held_force(&self, step: u64) -> Option<[f64; shared_types::MAX_DOF]> {
        self.force_hold.map(|hold| {
            let start = step / hold.steps * hold.steps;
            self.forces.at(start as f64 * self.h)
        })
    }

    fn advance(&mut self) -> Result<(), SimError> {
        let t = self.step as f64 * self.h;
        let n = self.robot.n_dof();
        let held = self.held_force(self.step);
        let (robot, fuel, base0, forces) = (self.robot, self.fuel_burn, self.base0, &self.forces);
        let next = rk4_step(n, &self.state, t, self.h, |t, q, dq| {
            let tau = held.unwrap_or_else(|| forces.at(t));
            let r = robot_at(&robot, fuel.as_ref(), base0, t);
            forward_dynamics(&r, q, dq, &tau, t).map(|a| (a, tau))
        })
        .map_err(|e| self.err(e))?;
        self.state = next;
        self.step += 1;
        Ok(())
    }

    /// Advances to the next output instant and returns its output, or `None` after the last.
    pub fn next_output(&mut self) -> Result<Option<SimOutput>, SimError> {
        if self.failed || self.next_row >= self.n_outputs {
            return Ok(None);
        }
        let target = self.next_row * self.steps_per_output;
        let r = (|| {
            loop {
                self.maybe_capture()?;
                if self.step >= target {
                    break;
                }
                self.advance()?;
            }
            let t = self.next_row as f64 / self.output_rate;
            let robot = self.robot_at(t);
            // with a hold every sample instant starts one: the logged forces are the applied
            let tau = self
                .held_force(self.step)
                .unwrap_or_else(|| self.forces.at(t));
            let ddq = forward_dynamics(&robot, &self.state.q, &self.state.dq, &tau, t)
                .map_err(|e| self.err(e))?;
            let mut truth_sample = Sample::zeroed(robot.n_links);
            truth_sample.t = t;
            truth_sample.q = self.state.q;
            truth_sample.dq = self.state.dq;
            truth_sample.ddq = ddq;
            truth_sample.tau = tau;
            truth_sample.gripper = self.captured;
            let sample = self.sensors.measure(&truth_sample);
            Ok(SimOutput {
                sample,
                truth: Truth::new(&robot, truth_sample),
            })
        })();
        match r {
            Ok(o) => {
                self.next_row += 1;
                Ok(Some(o))
            }
            Err(e) => {
                self.failed = true;
                Err(e)
            }
        }
    }

    /// Whether the sample log carries a `gripper` column (the scenario has a capture).
    pub fn with_gripper(&self) -> bool {
        self.with_gripper
    }
}

impl Iterator for Simulator {
    type Item = Result<SimOutput, SimError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_output().transpose()
    }
}

fn robot_at(robot: &Robot, fuel: Option<&FuelBurn>, base0: (f64, f64), t: f64) -> Robot {
    let mut r = *robot;
    if let Some(b) = fuel {
        let (m, i) = b.base_at(t, base0.0, base0.1);
        r.mass[0] = m;
        r.izz[0] = i;
    }
    r
}

/// What a run wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    pub rows: u64,
    pub t_end: f64,
    /// RK4 grid time of the capture, if any
    pub capture_time: Option<f64>,
    pub momentum_start: Momentum,
    pub momentum_end: Momentum,
    pub kinetic_energy_start: f64,
    pub kinetic_energy_end: f64,
    /// work of the generalized forces over the run (J)
    pub work: f64,
    pub samples: PathBuf,
    pub truth: PathBuf,
    pub model: PathBuf,
}

/// Failure of [`simulate_to_dir`].
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error("output directory {path}: cannot create: {source}")]
    CreateDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// Runs the scenario and writes `samples.csv`, `truth.csv` and `model.toml` into `dir`.
pub fn simulate_to_dir(s: &Scenario, dir: &Path) -> Result<SimSummary, SimulateError> {
    std::fs::create_dir_all(dir).map_err(|source| SimulateError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let samples = dir.join("samples.csv");
    let truth = dir.join("truth.csv");
    let model = dir.join("model.toml");
    let write_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SimulateError::Write { path, source }
    };
    std::fs::write(&model, s.prior_model().to_toml()).map_err(write_err(&model))?;

    let mut sim = Simulator::new(s)?;
    let momentum_start = sim.momentum();
    let kinetic_energy_start = sim.kinetic_energy();
    let file = std::fs::File::create(&samples).map_err(write_err(&samples))?;
    let mut log = SampleLogWriter::new(BufWriter::new(file), s.robot.n_links(), sim.with_gripper())
        .map_err(write_err(&samples))?;
    let file = std::fs::File::create(&truth).map_err(write_err(&truth))?;
    let mut tw = TruthWriter::new(BufWriter::new(file), &s.robot).map_err(write_err(&truth))?;
    let mut rows = 0;
    let mut t_end = 0.0;
    while let Some(out) = sim.next_output()? {
        log.write(&out.sample).map_err(write_err(&samples))?;
        tw.write(&out.truth).map_err(write_err(&truth))?;
        rows += 1;
        t_end = out.sample.t;
    }
    log.finish().map_err(write_err(&samples))?;
    tw.finish().map_err(write_err(&truth))?;
    Ok(SimSummary {
        rows,
        t_end,
        capture_time: s.capture.map(|c| c.step as f64 * s.rk4_step),
        momentum_start,
        momentum_end: sim.momentum(),
        kinetic_energy_start,
        kinetic_energy_end: sim.kinetic_energy(),
        work: sim.state().work,
        samples,
        truth,
        model,
    })
}
