//! Per-run iceoryx2 configuration: every run uses its own file prefix, so runs and tests in
//! parallel never see each other's services.

use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use shared_types::messages::ProcessKind;
use std::path::{Path, PathBuf};

/// Environment variable naming the per-run prefix (the `--iox-prefix` flag wins over it).
pub const PREFIX_ENV: &str = "SPACE_ROBOT_IOX_PREFIX";
/// Environment variable naming an iceoryx2 TOML config file (the `--iox-config` flag wins).
pub const CONFIG_ENV: &str = "SPACE_ROBOT_IOX_CONFIG";
/// Prefix used when none is given.
pub const DEFAULT_PREFIX: &str = "space_robot_";

/// Where the iceoryx2 settings of this process come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IpcSettings {
    /// File prefix of every shared-memory resource of the run.
    pub prefix: String,
    /// Optional iceoryx2 config file (`deploy/iceoryx2.toml`).
    pub config_file: Option<PathBuf>,
}

/// The settings cannot be turned into an iceoryx2 config.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("iceoryx2 prefix \"{0}\": use 1 to 32 characters of [A-Za-z0-9_.-]")]
    Prefix(String),
    #[error("iceoryx2 config file {path}: {reason}")]
    File { path: PathBuf, reason: String },
    #[error("iceoryx2 node for {process}: {reason}")]
    Node {
        process: &'static str,
        reason: String,
    },
}

/// The iceoryx2 options of every process's command line (`#[command(flatten)]`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct IpcArgs {
    /// iceoryx2 resource prefix of this run (default: $SPACE_ROBOT_IOX_PREFIX)
    #[arg(long)]
    pub iox_prefix: Option<String>,
    /// iceoryx2 config file (default: $SPACE_ROBOT_IOX_CONFIG, else built-in defaults)
    #[arg(long)]
    pub iox_config: Option<PathBuf>,
}

impl IpcArgs {
    /// The flags, falling back to the environment, then to the defaults.
    pub fn settings(&self) -> IpcSettings {
        IpcSettings::resolve(self.iox_prefix.clone(), self.iox_config.clone())
    }
}

impl IpcSettings {
    /// From explicit flags, falling back to the environment, then to the defaults.
    pub fn resolve(prefix: Option<String>, config_file: Option<PathBuf>) -> IpcSettings {
        IpcSettings {
            prefix: prefix
                .or_else(|| std::env::var(PREFIX_ENV).ok())
                .unwrap_or_else(|| DEFAULT_PREFIX.to_string()),
            config_file: config_file.or_else(|| std::env::var_os(CONFIG_ENV).map(PathBuf::from)),
        }
    }

    /// The iceoryx2 config: the file (or defaults) with this run's prefix.
    pub fn config(&self) -> Result<Config, ConfigError> {
        let valid = !self.prefix.is_empty()
            && self.prefix.len() <= 32
            && self
                .prefix
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b));
        if !valid {
            return Err(ConfigError::Prefix(self.prefix.clone()));
        }
        let mut config = match &self.config_file {
            None => Config::default(),
            Some(path) => load_file(path)?,
        };
        config.global.prefix = FileName::new(self.prefix.as_bytes())
            .map_err(|_| ConfigError::Prefix(self.prefix.clone()))?;
        Ok(config)
    }
}

fn load_file(path: &Path) -> Result<Config, ConfigError> {
    let err = |reason: String| ConfigError::File {
        path: path.to_path_buf(),
        reason,
    };
    let absolute = std::path::absolute(path).map_err(|e| err(e.to_string()))?;
    let text = absolute
        .to_str()
        .ok_or_else(|| err("path is not UTF-8".into()))?;
    if !absolute.is_file() {
        return Err(err("no such file".into()));
    }
    let file_path = FilePath::new(text.as_bytes()).map_err(|e| err(format!("{e:?}")))?;
    Config::from_file(&file_path).map_err(|e| err(format!("{e}")))
}

/// Creates this process's node (signal handling is ours, see [`crate::signals`]).
pub fn create_node(
    config: &Config,
    process: ProcessKind,
) -> Result<Node<ipc::Service>, ConfigError> {
    let node_err = |reason: String| ConfigError::Node {
        process: process.name(),
        reason,
    };
    let name = NodeName::new(process.name()).map_err(|e| node_err(format!("{e:?}")))?;
    // a process that replaces a dead one (restart, new simulator) first frees the ports the
    // dead one still holds in the services of this prefix
    if let Ok(r) = crate::cleanup::remove_dead_nodes(config) {
        if r.dead_nodes_removed > 0 {
            eprintln!(
                "{}: removed the resources of {} dead node(s)",
                process.name(),
                r.dead_nodes_removed
            );
        }
    }
    NodeBuilder::new()
        .name(&name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| node_err(format!("{e:?}")))
}

/// Quietens iceoryx2's own logging to warnings (or `IOX2_LOG_LEVEL`).
pub fn init_logging() {
    set_log_level_from_env_or(LogLevel::Warn);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefix_is_validated() {
        let s = IpcSettings {
            prefix: "run/../x".into(),
            config_file: None,
        };
        assert!(s.config().unwrap_err().to_string().contains("run/../x"));
        let s = IpcSettings {
            prefix: "sr_test_1".into(),
            config_file: None,
        };
        assert_eq!(s.config().unwrap().global.prefix.as_bytes(), b"sr_test_1");
    }

    #[test]
    fn missing_config_file_is_named() {
        let s = IpcSettings {
            prefix: "x".into(),
            config_file: Some("/nonexistent/iox.toml".into()),
        };
        let e = s.config().unwrap_err().to_string();
        assert!(e.contains("/nonexistent/iox.toml"), "{e}");
    }
}
