//! Runs a spatial scenario: RK4 between output rows, capture at the first step at or after
//! its time, fuel burn, seeded sensor noise, and the run files (`samples.csv` in the spatial
//! log format, `truth.csv`, `model.toml`).

use super::dynamics::{SpatialChain, SpatialState};
use super::scenario::{SpatialNoise, SpatialScenario};
use glam::{DQuat, DVec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use shared_types::spatial::{SpatialSample, SpatialSampleLogWriter, SPATIAL_PARAMS_PER_BODY};
use std::io::Write;
use std::path::Path;

/// One output row: what the sensors report, the noise-free truth, and the true parameters
/// (reported form, `[m, c, I_C]` per body).
#[derive(Debug, Clone)]
pub struct SpatialOutput {
    pub sample: SpatialSample,
    pub truth: SpatialSample,
    pub params: Vec<f64>,
}

/// Iterator over the output rows of a spatial scenario.
pub struct SpatialSimulator<'a> {
    scenario: &'a SpatialScenario,
    chain: SpatialChain,
    state: SpatialState,
    step: u64,
    steps_per_row: u64,
    rows: u64,
    row: u64,
    captured: bool,
    rng: ChaCha8Rng,
}

impl<'a> SpatialSimulator<'a> {
    pub fn new(scenario: &'a SpatialScenario) -> Self {
        let steps_per_row = (1.0 / (scenario.output_rate * scenario.rk4_step)).round() as u64;
        SpatialSimulator {
            scenario,
            chain: SpatialChain::new(&scenario.robot),
            state: scenario.initial,
            step: 0,
            steps_per_row,
            rows: (scenario.duration * scenario.output_rate + 1e-9).floor() as u64 + 1,
            row: 0,
            captured: false,
            rng: ChaCha8Rng::seed_from_u64(scenario.noise.map_or(0, |n| n.seed)),
        }
    }

    fn time(&self) -> f64 {
        self.step as f64 * self.scenario.rk4_step
    }

    fn maybe_capture(&mut self) {
        if let Some((tc, payload)) = &self.scenario.capture {
            if !self.captured && self.time() >= *tc - 1e-12 {
                let chain = self.scenario.chain_at(&self.chain, self.time());
                let (after, state) = chain.capture(&self.state, payload);
                self.chain.bodies[self.chain.n_links] = after.bodies[after.n_links];
                self.state = state;
                self.captured = true;
            }
        }
    }

    fn truth_sample(&self) -> SpatialSample {
        let t = self.time();
        let n = self.chain.n_links;
        let tau = self.scenario.forces_at(t);
        let chain = self.scenario.chain_at(&self.chain, t);
        let du = chain.accelerations(&self.state, &tau);
        let mut s = SpatialSample::zeroed(n);
        s.t = t;
        let st = &self.state;
        s.q[..3].copy_from_slice(&st.position.to_array());
        s.q[3..7].copy_from_slice(&[st.attitude.w, st.attitude.x, st.attitude.y, st.attitude.z]);
        s.q[7..7 + n].copy_from_slice(&st.q[..n]);
        s.dq[..6 + n].copy_from_slice(&st.u[..6 + n]);
        s.ddq[..6 + n].copy_from_slice(&du[..6 + n]);
        s.tau[..6 + n].copy_from_slice(&tau[..6 + n]);
        s.gripper = self.captured;
        s
    }

    fn params(&self) -> Vec<f64> {
        let chain = self.scenario.chain_at(&self.chain, self.time());
        let mut out = Vec::with_capacity(SPATIAL_PARAMS_PER_BODY * (chain.n_links + 1));
        for b in &chain.bodies[..=chain.n_links] {
            out.push(b.mass);
            out.extend(b.com.to_array());
            out.extend(b.inertia_components());
        }
        out
    }
}

/// The measured sample: Gaussian draws in a fixed order per row (x, y, z, attitude rotation
/// vector, q1..qn, every rate, every acceleration), all drawn whatever the SDs.
pub fn measure(truth: &SpatialSample, noise: &SpatialNoise, rng: &mut ChaCha8Rng) -> SpatialSample {
    let mut draw = || -> f64 { StandardNormal.sample(rng) };
    let mut s = *truth;
    let n = truth.n_links;
    for i in 0..3 {
        s.q[i] += noise.position * draw();
    }
    let dphi = DVec3::new(draw(), draw(), draw()) * noise.attitude;
    let q = DQuat::from_xyzw(s.q[4], s.q[5], s.q[6], s.q[3]) * DQuat::from_scaled_axis(dphi);
    let q = q.normalize();
    s.q[3..7].copy_from_slice(&[q.w, q.x, q.y, q.z]);
    for k in 0..n {
        s.q[7 + k] += noise.joint * draw();
    }
    for i in 0..6 + n {
        s.dq[i] += if i < 3 { noise.velocity } else { noise.rate } * draw();
    }
    for i in 0..6 + n {
        s.ddq[i] += if i < 3 {
            noise.accel
        } else {
            noise.angular_accel
        } * draw();
    }
    s
}

impl Iterator for SpatialSimulator<'_> {
    type Item = SpatialOutput;

    fn next(&mut self) -> Option<SpatialOutput> {
        if self.row >= self.rows {
            return None;
        }
        // advance to this row's step, capturing at the first step at or after its time
        let target = self.row * self.steps_per_row;
        self.maybe_capture();
        while self.step < target {
            let t = self.time();
            let sc = self.scenario;
            let base = self.chain.clone();
            self.state = SpatialChain::rk4_step(
                &self.state,
                t,
                sc.rk4_step,
                &|t| sc.chain_at(&base, t),
                &|t| sc.forces_at(t),
            );
            self.step += 1;
            self.maybe_capture();
        }
        let truth = self.truth_sample();
        let sample = match &self.scenario.noise {
            Some(n) => measure(&truth, n, &mut self.rng),
            None => truth,
        };
        self.row += 1;
        Some(SpatialOutput {
            sample,
            truth,
            params: self.params(),
        })
    }
}

/// What a spatial run wrote.
#[derive(Debug, Clone, Copy)]
pub struct SpatialSummary {
    pub rows: u64,
    pub t_end: f64,
    pub capture_time: Option<f64>,
}

/// Runs the scenario and writes `samples.csv`, `truth.csv` and `model.toml` into `dir`.
pub fn simulate_spatial_to_dir(
    scenario: &SpatialScenario,
    dir: &Path,
) -> Result<SpatialSummary, String> {
    let io = |what: &str, e: std::io::Error| format!("{}: cannot write {what}: {e}", dir.display());
    std::fs::create_dir_all(dir).map_err(|e| io("the directory", e))?;
    let n = scenario.robot.n_links();
    let samples =
        std::fs::File::create(dir.join("samples.csv")).map_err(|e| io("samples.csv", e))?;
    let mut log = SpatialSampleLogWriter::new(
        std::io::BufWriter::new(samples),
        n,
        scenario.capture.is_some(),
    )
    .map_err(|e| io("samples.csv", e))?;
    let truth = std::fs::File::create(dir.join("truth.csv")).map_err(|e| io("truth.csv", e))?;
    let mut truth = std::io::BufWriter::new(truth);
    let mut header = String::from("t");
    for b in &scenario.robot.bodies {
        for p in shared_types::spatial::SpatialParam::ALL {
            header.push_str(&format!(",{}.{}", b.name, p.name()));
        }
    }
    writeln!(truth, "{header}").map_err(|e| io("truth.csv", e))?;
    let mut summary = SpatialSummary {
        rows: 0,
        t_end: 0.0,
        capture_time: None,
    };
    for out in SpatialSimulator::new(scenario) {
        log.write(&out.sample).map_err(|e| io("samples.csv", e))?;
        let mut line = format!("{}", out.truth.t);
        for v in &out.params {
            line.push_str(&format!(",{v}"));
        }
        writeln!(truth, "{line}").map_err(|e| io("truth.csv", e))?;
        if out.truth.gripper && summary.capture_time.is_none() {
            summary.capture_time = Some(out.truth.t);
        }
        summary.rows += 1;
        summary.t_end = out.truth.t;
    }
    log.finish().map_err(|e| io("samples.csv", e))?;
    truth.flush().map_err(|e| io("truth.csv", e))?;
    std::fs::write(dir.join("model.toml"), scenario.prior_model.to_toml())
        .map_err(|e| io("model.toml", e))?;
    Ok(summary)
}
