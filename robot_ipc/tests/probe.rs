//! The raw-hop probe runs two processes over iceoryx2 and accounts for every message.

use std::process::Command;

#[test]
fn ipc_probe_receives_or_counts_every_message() {
    let out = Command::new(env!("CARGO_BIN_EXE_ipc_probe"))
        .args(["--count", "300", "--period-us", "200", "--warmup", "5"])
        .args(["--label", "probe test"])
        .output()
        .expect("spawn ipc_probe");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let row: Vec<&str> = stdout
        .lines()
        .nth(1)
        .expect("a data row")
        .split('\t')
        .collect();
    assert_eq!(row[0], "probe test");
    let recorded: u64 = row[1].parse().unwrap();
    // "sent 300, received R, lost L, recorded N": R + L = 300, N = R minus the warm-up ticks received
    let field = |name: &str| -> u64 {
        let i = stderr
            .find(name)
            .unwrap_or_else(|| panic!("{name} in {stderr}"))
            + name.len();
        stderr[i..]
            .trim_start()
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let (received, lost) = (field("received"), field("lost"));
    assert_eq!(received + lost, 300, "{stderr}");
    // ticks 0..5 are the warm-up, not recorded
    assert!(recorded <= received && recorded + 5 >= received, "{stderr}");
    assert_eq!(field("recorded"), recorded);
}
