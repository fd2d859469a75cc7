//! Stale resources: nodes of dead processes and services left behind under a run's prefix.

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

/// Result of a cleanup pass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    pub alive_nodes: usize,
    pub dead_nodes_removed: usize,
    pub dead_nodes_failed: usize,
}

/// Listing nodes or services failed.
#[derive(Debug, thiserror::Error)]
pub enum CleanupError {
    #[error("cannot list iceoryx2 nodes: {0}")]
    ListNodes(String),
    #[error("cannot list iceoryx2 services: {0}")]
    ListServices(String),
}

/// Removes the resources of every dead node under `config`'s prefix.
pub fn remove_dead_nodes(config: &Config) -> Result<CleanupReport, CleanupError> {
    let mut report = CleanupReport::default();
    Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(_) => report.alive_nodes += 1,
            NodeState::Dead(view) => match view.try_remove_stale_resources() {
                Ok(()) => report.dead_nodes_removed += 1,
                Err(_) => report.dead_nodes_failed += 1,
            },
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| CleanupError::ListNodes(format!("{e:?}")))?;
    Ok(report)
}

/// Names of the services that exist under `config`'s prefix.
pub fn list_services(config: &Config) -> Result<Vec<String>, CleanupError> {
    let mut names = Vec::new();
    ipc::Service::list(config, |details| {
        names.push(details.static_details.name().to_string());
        CallbackProgression::Continue
    })
    .map_err(|e| CleanupError::ListServices(format!("{e:?}")))?;
    names.sort();
    names.dedup();
    Ok(names)
}

/// Number of nodes (alive or not) under `config`'s prefix.
pub fn count_nodes(config: &Config) -> Result<usize, CleanupError> {
    let mut n = 0;
    Node::<ipc::Service>::list(config, |_| {
        n += 1;
        CallbackProgression::Continue
    })
    .map_err(|e| CleanupError::ListNodes(format!("{e:?}")))?;
    Ok(n)
}
