//! The `run` and `replay` commands: a scenario simulated live, or a recorded sample log, sent
//! through [`crate::publisher::SamplePublisher`]; planar or spatial (INTERFACE.md Extensions),
//! on the same services.

use crate::publisher::{
    links_in_log, spatial_truth, PublishError, PublishOptions, PublishSummary, SamplePublisher,
};
use crate::spatial::{SpatialScenario, SpatialSimulator};
use crate::{Scenario, Simulator};
use shared_types::spatial::SpatialSampleLogReader;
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

/// Simulates `s` and publishes every output instant with its truth (in realtime at
/// `opts.rate_hz`, normally `s.output_rate`). With `model_out`, writes the scenario's prior
/// model there first (what the estimator should load).
pub fn run_scenario(
    s: &Scenario,
    opts: PublishOptions,
    model_out: Option<&Path>,
) -> Result<PublishSummary, LiveError> {
    if let Some(path) = model_out {
        std::fs::write(path, s.prior_model().to_toml()).map_err(|source| {
            LiveError::WriteModel {
                path: path.to_path_buf(),
                source,
            }
        })?;
    }
    let mut sim = Simulator::new(s)?;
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

/// Simulates the spatial scenario `s` and publishes every output row with its truth, like
/// [`run_scenario`].
pub fn run_spatial_scenario(
    s: &SpatialScenario,
    opts: PublishOptions,
    model_out: Option<&Path>,
) -> Result<PublishSummary, LiveError> {
    if let Some(path) = model_out {
        std::fs::write(path, s.prior_model.to_toml()).map_err(|source| LiveError::WriteModel {
            path: path.to_path_buf(),
            source,
        })?;
    }
    let mut publisher = SamplePublisher::new_spatial(opts, s.robot.n_links(), s.capture.is_some())?;
    publisher.wait_for_consumers()?;
    let result = (|| {
        for (tick, out) in SpatialSimulator::new(s).enumerate() {
            let truth = spatial_truth(&out.params, out.truth.gripper);
            publisher.publish_spatial(tick as u64, &out.sample, Some(&truth))?;
        }
        Ok::<(), LiveError>(())
    })();
    finish(publisher, result)
}

/// Whether a sample log's header is that of a spatial log (it has the quaternion column `qw`).
pub fn is_spatial_log(input: &Path) -> Result<bool, LiveError> {
    use std::io::BufRead;
    let f = std::fs::File::open(input)
        .map_err(|e| LiveError::Log(format!("sample log {}: {e}", input.display())))?;
    let mut first = String::new();
    std::io::BufReader::new(f)
        .read_line(&mut first)
        .map_err(|e| LiveError::Log(format!("sample log {}: {e}", input.display())))?;
    Ok(first.trim().split(',').any(|c| c.trim() == "qw"))
}

/// Publishes a recorded sample log, one tick per row (tick = row index), from row `from_tick`;
/// a spatial log (INTERFACE.md Extensions) as spatial samples.
pub fn replay_log(
    input: &Path,
    from_tick: u64,
    opts: PublishOptions,
) -> Result<PublishSummary, LiveError> {
    let n_links = links_in_log(input).map_err(LiveError::Log)?;
    if is_spatial_log(input)? {
        let reader = SpatialSampleLogReader::open(input, n_links)?;
        let mut publisher = SamplePublisher::new_spatial(opts, n_links, reader.has_gripper())?;
        publisher.wait_for_consumers()?;
        let result = (|| {
            for (tick, sample) in reader.enumerate() {
                let sample = sample?;
                if (tick as u64) < from_tick {
                    continue;
                }
                publisher.publish_spatial(tick as u64, &sample, None)?;
            }
            Ok::<(), LiveError>(())
        })();
        return finish(publisher, result);
    }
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

/// Rows of a log read to find its rate.
const RATE_ROWS: usize = 1001;

/// The sample rate of a recorded log, from its t column: 1 / the median interval between the
/// first [`RATE_ROWS`] rows (robust to a few missing rows). A log of one row has no interval:
/// [`crate::scenario::DEFAULT_OUTPUT_RATE`]. A row that cannot be read is the reader's error
/// (the replay would fail on it too).
pub fn log_rate_hz(input: &Path) -> Result<f64, LiveError> {
    let n_links = links_in_log(input).map_err(LiveError::Log)?;
    let mut t = Vec::with_capacity(RATE_ROWS);
    if is_spatial_log(input)? {
        for sample in SpatialSampleLogReader::open(input, n_links)?.take(RATE_ROWS) {
            t.push(sample?.t);
        }
    } else {
        for sample in SampleLogReader::open(input, n_links)?.take(RATE_ROWS) {
            t.push(sample?.t);
        }
    }
    Ok(rate_of(&t).unwrap_or(crate::scenario::DEFAULT_OUTPUT_RATE))
}

/// 1 / the median of the intervals of increasing times `t`, the interval taken to whole
/// nanoseconds (the schedule's resolution; `0.01` written in a log is 0.01000000000000002 s
/// apart from its neighbour); None with fewer than 2 times.
pub fn rate_of(t: &[f64]) -> Option<f64> {
    let mut dt: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if dt.is_empty() {
        return None;
    }
    dt.sort_by(f64::total_cmp);
    let ns = (dt[dt.len() / 2] * 1e9).round().max(1.0);
    Some(1e9 / ns)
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

#[cfg(test)]
mod tests {
    use super::rate_of;

    #[test]
    fn the_rate_is_that_of_the_median_interval() {
        let t: Vec<f64> = (0..101).map(|i| f64::from(i) / 50.0).collect();
        assert_eq!(rate_of(&t), Some(50.0));
        let t: Vec<f64> = (0..101).map(|i| f64::from(i) * 0.01).collect();
        assert_eq!(rate_of(&t), Some(100.0));
        // rows missing here and there do not change it
        let holed: Vec<f64> = t
            .iter()
            .copied()
            .enumerate()
            .filter(|(i, _)| i % 7 != 3)
            .map(|(_, t)| t)
            .collect();
        assert_eq!(rate_of(&holed), Some(100.0));
        assert_eq!(rate_of(&[0.0]), None);
        assert_eq!(rate_of(&[]), None);
    }
}

#[cfg(test)]
mod spatial_tests {
    use super::{is_spatial_log, log_rate_hz};
    use crate::publisher::spatial_truth;
    use shared_types::messages::robot_kind;
    use shared_types::spatial::{
        SpatialParam, SpatialParamId, SpatialSample, SpatialSampleLogWriter,
    };

    #[test]
    fn a_spatial_log_is_told_from_a_planar_one_and_its_rate_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("samples.csv");
        let f = std::fs::File::create(&path).unwrap();
        let mut w = SpatialSampleLogWriter::new(f, 2, true).unwrap();
        for k in 0..11 {
            let mut s = SpatialSample::zeroed(2);
            s.t = f64::from(k) / 50.0;
            w.write(&s).unwrap();
        }
        w.finish().unwrap();
        assert!(is_spatial_log(&path).unwrap());
        assert_eq!(log_rate_hz(&path).unwrap(), 50.0);
        let planar = dir.path().join("planar.csv");
        std::fs::write(&planar, "t,x,y,theta,q1\n").unwrap();
        assert!(!is_spatial_log(&planar).unwrap());
    }

    #[test]
    fn the_spatial_truth_carries_each_body_block_in_order() {
        let params: Vec<f64> = (0..30).map(f64::from).collect();
        let m = spatial_truth(&params, true);
        assert_eq!(
            (m.n_bodies, m.robot, m.captured),
            (3, robot_kind::SPATIAL, 1)
        );
        let id = SpatialParamId::new(2, SpatialParam::Iyz);
        assert_eq!(m.spatial_value(id), Some(29.0));
        assert_eq!(
            m.spatial_value(SpatialParamId::new(3, SpatialParam::Mass)),
            None
        );
    }
}
