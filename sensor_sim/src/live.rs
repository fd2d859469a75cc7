//! The `run` and `replay` commands: a scenario simulated live, or a recorded sample log, sent
//! through [`crate::publisher::SamplePublisher`].

use crate::publisher::{
    links_in_log, PublishError, PublishOptions, PublishSummary, SamplePublisher,
};
use crate::{Scenario, Simulator};
use shared_types::SampleLogReader;
use std::path::Path;

/// A live run failed.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error(transparent)]
    Scenario(#[from] crate::ScenarioError),
    #[error(transparent)]
    Sim(#[from] crate::SimError),
    #[error(transparent)]
    SampleLog(#[from] shared_types::SampleLogError),
    #[error("{0}")]
    Log(String),
    #[error(transparent)]
    Publish(#[from] PublishError),
    #[error("model file {path}: cannot write: {source}")]
    WriteModel {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
}

/// Simulates `scenario` and publishes every output instant with its truth. With `model_out`,
/// writes the scenario's prior model there first (what the estimator should load).
pub fn run_scenario(
    scenario: &Path,
    opts: PublishOptions,
    model_out: Option<&Path>,
) -> Result<PublishSummary, LiveError> {
    let s = Scenario::load(scenario)?;
    if let Some(path) = model_out {
        std::fs::write(path, s.prior_model().to_toml()).map_err(|source| {
            LiveError::WriteModel {
                path: path.to_path_buf(),
                source,
            }
        })?;
    }
    let mut sim = Simulator::new(&s)?;
    let mut publisher = SamplePublisher::new(opts, s.robot.n_links(), sim.with_gripper())?;
    publisher.wait_for_consumers()?;
    let mut tick = 0;
    let result = (|| {
        while let Some(out) = sim.next_output()? {
            publisher.publish(tick, &out.sample, Some(&out.truth))?;
            tick += 1;
        }
        Ok::<(), LiveError>(())
    })();
    finish(publisher, result)
}

/// Publishes a recorded sample log, one tick per row (tick = row index), from row `from_tick`.
pub fn replay_log(
    input: &Path,
    from_tick: u64,
    opts: PublishOptions,
) -> Result<PublishSummary, LiveError> {
    let n_links = links_in_log(input).map_err(LiveError::Log)?;
    let reader = SampleLogReader::open(input, n_links)?;
    let mut publisher = SamplePublisher::new(opts, n_links, reader.has_gripper())?;
    publisher.wait_for_consumers()?;
    let result = (|| {
        for (tick, sample) in reader.enumerate() {
            let sample = sample?;
            if (tick as u64) < from_tick {
                continue;
            }
            publisher.publish(tick as u64, &sample, None)?;
        }
        Ok::<(), LiveError>(())
    })();
    finish(publisher, result)
}

fn finish(
    publisher: SamplePublisher,
    result: Result<(), LiveError>,
) -> Result<PublishSummary, LiveError> {
    match result {
        Ok(()) => Ok(publisher.finish(None)?),
        Err(e) => {
            // tell the consumers, then report the original failure
            let _ = publisher.finish(Some(&e.to_string()));
            Err(e)
        }
    }
}
