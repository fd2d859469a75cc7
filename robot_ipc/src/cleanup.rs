//! Stale resources: nodes of dead processes and services left behind under a run's prefix,
//! and the prefix's node-counter segment once the run is over.

use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};

/// Where iceoryx2 0.10 puts POSIX shared memory on Linux.
pub const SHM_DIR: &str = "/dev/shm";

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
    #[error("cannot remove the iceoryx2 node-counter segment of prefix {prefix}: {reason}")]
    RemoveSegment { prefix: String, reason: String },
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

/// What [`release_domain`] found and did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DomainRelease {
    /// Dead nodes whose resources were removed first.
    pub dead_nodes_removed: usize,
    /// Nodes still there (alive, or dead and not removable): the segment is then kept.
    pub nodes_left: usize,
    /// Services still there: the segment is then kept.
    pub services_left: Vec<String>,
    /// Whether the node-counter segment existed and was removed.
    pub segment_removed: bool,
}

/// Ends the use of `config`'s prefix: removes dead nodes and, when no node and no service is
/// left, the prefix's node-counter segment (`<prefix>..._node.<version>.global_mgmt` in
/// /dev/shm).
///
/// iceoryx2 0.10 creates that segment with the first node of a prefix (`GlobalManagementSegment`,
/// a counter that makes node ids unique) as a persistent storage without ownership: no node
/// removes it, by design, so a per-run prefix leaves one file per run. The only removal in 0.10
/// is `GlobalManagementSegment::remove`, exposed as `iceoryx2::testing::remove_global_mgmt_segment`,
/// safe only when no process uses the prefix any more. Call this when every process of the
/// run has ended (the launcher does, after the run); a process that opens the prefix later
/// simply creates a new counter.
pub fn release_domain(config: &Config) -> Result<DomainRelease, CleanupError> {
    let removed = remove_dead_nodes(config)?;
    let mut release = DomainRelease {
        dead_nodes_removed: removed.dead_nodes_removed,
        nodes_left: count_nodes(config)?,
        services_left: list_services(config)?,
        segment_removed: false,
    };
    if release.nodes_left == 0 && release.services_left.is_empty() {
        // SAFETY: no node of this prefix exists (counted just above), so no process uses
        // the segment; see the function's documentation for a process starting afterwards.
        release.segment_removed =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(config) }
                .map_err(|e| CleanupError::RemoveSegment {
                    prefix: prefix_of(config),
                    reason: format!("{e:?}"),
                })?;
    }
    Ok(release)
}

fn prefix_of(config: &Config) -> String {
    String::from_utf8_lossy(config.global.prefix.as_bytes()).into_owned()
}

/// Every file of `config`'s prefix in the iceoryx2 folder (its root path, recursively) and in
/// /dev/shm: after a run and [`release_domain`], there must be none.
pub fn files_of_prefix(config: &Config) -> Vec<PathBuf> {
    let prefix = prefix_of(config);
    let root =
        PathBuf::from(String::from_utf8_lossy(config.global.root_path().as_bytes()).as_ref());
    let mut found = Vec::new();
    collect(&root, &prefix, true, &mut found);
    collect(Path::new(SHM_DIR), &prefix, false, &mut found);
    found.sort();
    found
}

fn collect(dir: &Path, prefix: &str, recurse: bool, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
        if is_dir && recurse {
            collect(&path, prefix, true, found);
        } else if !is_dir && e.file_name().to_string_lossy().starts_with(prefix) {
            found.push(path);
        }
    }
}
