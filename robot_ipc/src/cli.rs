//! The command-line vocabulary of every binary (README, "Command lines") and its check, run by
//! each binary's unit tests over its whole `clap` command tree:
//!
//! - `--input FILE` / `--output FILE`: a command's main input and output file (INTERFACE.md:
//!   `estimator offline --model --input --output`); `--output-dir DIR`: a directory of outputs;
//!   `--<what>-output FILE`: a further output file (`--samples-output`, `--model-output`,
//!   `--rows-output`).
//! - a quantity with a unit ends in it: `-s`, `-ms`, `-us`, `-hz` (`--startup-timeout-s`,
//!   `--budget-us`, `--rate-hz`); counts say what they count in their help (`ticks`).
//!   INTERFACE.md's `--every SECONDS` keeps its published spelling.
//! - every option and argument has help text; every binary has `-V` / `--version`.
//! - old spellings stay accepted as hidden aliases ([`RETIRED`]).

/// Retired primary spellings and the name that replaces each; every one stays accepted as a
/// hidden `alias` of its replacement.
pub const RETIRED: &[(&str, &str)] = &[
    ("out", "output-dir"),
    ("out-dir", "output-dir"),
    ("samples-out", "samples-output"),
    ("model-out", "model-output"),
    ("rows-csv", "rows-output"),
    ("rate", "rate-hz"),
    ("startup-timeout", "startup-timeout-s"),
    ("stop-timeout", "stop-timeout-s"),
];

/// Words of an option name that make it a quantity with a unit.
const UNIT_WORDS: &[&str] = &[
    "timeout",
    "deadline",
    "tolerance",
    "period",
    "age",
    "budget",
    "refresh",
    "grace",
    "rate",
    "duration",
    "delay",
];
/// The unit suffixes.
const UNITS: &[&str] = &["s", "ms", "us", "ns", "hz"];

/// Every departure of `cmd` (and its subcommands) from the vocabulary, one line each naming
/// the command and the option. Empty: the command line follows it.
pub fn vocabulary_problems(cmd: &clap::Command) -> Vec<String> {
    let mut problems = Vec::new();
    let mut cmd = cmd.clone();
    cmd.build();
    if cmd.get_version().is_none() {
        problems.push(format!("{}: no -V / --version", cmd.get_name()));
    }
    check(&cmd, cmd.get_name(), &mut problems);
    problems
}

/// For a binary's unit tests: `cmd` is a valid `clap` command ([`clap::Command::debug_assert`])
/// and follows the vocabulary ([`vocabulary_problems`] finds nothing).
pub fn assert_follows_vocabulary(cmd: clap::Command) {
    cmd.clone().debug_assert();
    let problems = vocabulary_problems(&cmd);
    assert!(problems.is_empty(), "{problems:#?}");
}

fn check(cmd: &clap::Command, path: &str, problems: &mut Vec<String>) {
    for arg in cmd.get_arguments() {
        let id = arg.get_id().as_str();
        if id == "help" || id == "version" {
            continue;
        }
        let name = match arg.get_long() {
            Some(l) => format!("--{l}"),
            None => format!("<{id}>"),
        };
        if arg.get_help().is_none() && arg.get_long_help().is_none() {
            problems.push(format!("{path} {name}: no help text"));
        }
        if let Some(long) = arg.get_long() {
            if let Some((_, new)) = RETIRED.iter().find(|(old, _)| *old == long) {
                problems.push(format!(
                    "{path} {name}: retired spelling; the name is --{new} (keep --{long} as a hidden alias)"
                ));
            }
            let words: Vec<&str> = long.split('-').collect();
            let has_unit_word = words.iter().any(|w| UNIT_WORDS.contains(w));
            let ends_in_unit = words.len() > 1 && UNITS.contains(words.last().unwrap_or(&""));
            if has_unit_word && !ends_in_unit {
                problems.push(format!(
                    "{path} {name}: a quantity with a unit must end in it (-s, -ms, -us, -hz)"
                ));
            }
            if let Some(v) = arg.get_visible_aliases().filter(|v| !v.is_empty()) {
                problems.push(format!(
                    "{path} {name}: visible aliases {v:?}; old spellings are hidden aliases"
                ));
            }
        }
    }
    for sub in cmd.get_subcommands() {
        if sub.get_name() == "help" {
            continue;
        }
        if sub.get_about().is_none() && sub.get_long_about().is_none() {
            problems.push(format!("{path} {}: no help text", sub.get_name()));
        }
        check(sub, &format!("{path} {}", sub.get_name()), problems);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{Arg, Command};

    #[test]
    fn each_rule_is_reported() {
        let cmd = Command::new("x")
            .arg(Arg::new("out").long("out").help("d"))
            .arg(Arg::new("model").long("model"))
            .arg(Arg::new("wait").long("startup-timeout").help("s"))
            .arg(
                Arg::new("o")
                    .long("output-dir")
                    .help("d")
                    .visible_alias("outdir"),
            );
        let p = vocabulary_problems(&cmd);
        let has = |s: &str| p.iter().any(|l| l.contains(s));
        assert!(has("x: no -V"), "{p:?}");
        assert!(
            has("--out: retired spelling; the name is --output-dir"),
            "{p:?}"
        );
        assert!(has("--model: no help text"), "{p:?}");
        assert!(has("--startup-timeout: retired"), "{p:?}");
        assert!(has("--startup-timeout: a quantity with a unit"), "{p:?}");
        assert!(has("--output-dir: visible aliases"), "{p:?}");
        assert_eq!(p.len(), 6, "{p:?}");
    }

    #[test]
    fn a_conforming_command_passes() {
        let cmd = Command::new("x")
            .version("1")
            .subcommand(Command::new("run").about("r").args([
                Arg::new("o").long("output-dir").help("d").alias("out"),
                Arg::new("t").long("startup-timeout-s").help("s"),
                Arg::new("r").long("rate-hz").help("r"),
                Arg::new("p").long("period-us").help("p"),
                Arg::new("c").long("checkpoint-every").help("ticks"),
            ]));
        assert_eq!(vocabulary_problems(&cmd), Vec::<String>::new());
    }
}
