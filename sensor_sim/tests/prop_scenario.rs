//! Property tests of the scenario parser (`Scenario::parse`, docs/SCENARIOS.md): (a) arbitrary
//! text never panics and every error names the file; (b) scenarios rendered from random valid
//! parameters parse to exactly those values; (c) one targeted mutation of a valid scenario
//! always gives an error naming the file and the line (TOML) or the field path (value checks).

#[path = "../../shared_types/tests/common/mod.rs"]
mod common;

use common::{cases, pos_upto, signed_upto};
use proptest::prelude::*;
use sensor_sim::Scenario;
use std::path::Path;

const PATH: &str = "scen arios/ßcenario.toml";

fn parse(text: &str) -> Result<Scenario, String> {
    Scenario::parse(text, Path::new(PATH)).map_err(|e| e.to_string())
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Other,
    /// > 0 with an upper limit
    Positive,
    /// finite, |v| <= limit (may be 0 or negative)
    Bounded,
    /// standard deviation >= 0
    Sd,
    /// array of this many bounded numbers
    Array(usize),
}

#[derive(Debug, Clone)]
struct Line {
    text: String,
    kind: Kind,
    field: String,
    required: bool,
}

fn line(text: String, kind: Kind, field: &str, required: bool) -> Line {
    Line {
        text,
        kind,
        field: field.to_string(),
        required,
    }
}

fn lit(v: f64) -> String {
    format!("{v:?}")
}

fn arr(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| lit(*x)).collect::<Vec<_>>().join(", ")
    )
}

/// (time, mass, izz, com, velocity)
type Capture = (f64, f64, f64, [f64; 2], [f64; 3]);

#[derive(Debug, Clone)]
struct Gen {
    n: usize,
    /// (mass, izz, com, joint)
    bodies: Vec<(f64, f64, [f64; 2], [f64; 2])>,
    duration: f64,
    rk4_step: f64,
    steps_per_output: u32,
    base: [f64; 3],
    base_rate: [f64; 3],
    q: Vec<f64>,
    dq: Vec<f64>,
    force: (usize, f64),
    capture: Option<Capture>,
    noise: Option<(u64, f64, f64, f64)>,
    p0: f64,
    forgetting: f64,
    prior_mass: f64,
}

fn gen() -> impl Strategy<Value = Gen> {
    (1..=8usize).prop_flat_map(|n| {
        let body = (
            pos_upto(1e8),
            pos_upto(1e12),
            [signed_upto(1e3), signed_upto(1e3)],
            [signed_upto(1e3), signed_upto(1e3)],
        );
        (
            (
                Just(n),
                prop::collection::vec(body, n + 1),
                prop::sample::select(&[1e-3, 5e-4, 1e-2, 0.1][..]),
                1..50u32,
                1..2000u32,
            ),
            (
                [signed_upto(1e6), signed_upto(1e6), signed_upto(1e6)],
                [signed_upto(1e6), signed_upto(1e6), signed_upto(1e6)],
                prop::collection::vec(signed_upto(1e6), n),
                prop::collection::vec(signed_upto(1e6), n),
                (0..3 + n, signed_upto(1e6)),
            ),
            (
                proptest::option::of((
                    0.0..1.0f64,
                    pos_upto(1e8),
                    pos_upto(1e12),
                    [signed_upto(1e3), signed_upto(1e3)],
                    [signed_upto(1e6), signed_upto(1e6), signed_upto(1e6)],
                )),
                proptest::option::of((0..=i64::MAX as u64, 0.0..1e6f64, 0.0..1e6f64, 0.0..1e6f64)),
                pos_upto(shared_types::MAX_P0),
                pos_upto(1.0),
                pos_upto(1e8),
            ),
        )
            .prop_map(
                |(
                    (n, bodies, rk4_step, spo, rows),
                    (base, base_rate, q, dq, force),
                    (capture, noise, p0, forgetting, prior_mass),
                )| {
                    let duration = rk4_step * spo as f64 * rows as f64;
                    Gen {
                        n,
                        bodies,
                        duration,
                        rk4_step,
                        steps_per_output: spo,
                        base,
                        base_rate,
                        q,
                        dq,
                        force,
                        // capture time as a fraction of the run, strictly positive
                        capture: capture.map(|(f, m, i, c, v)| {
                            (((f * duration) / 2.0).max(duration * 1e-3), m, i, c, v)
                        }),
                        noise,
                        p0,
                        forgetting,
                        prior_mass,
                    }
                },
            )
    })
}

fn channel(dof: usize) -> String {
    match dof {
        0 => "fx".into(),
        1 => "fy".into(),
        2 => "torque_base".into(),
        k => format!("tau{}", k - 2),
    }
}

fn render(g: &Gen) -> Vec<Line> {
    use Kind::*;
    let output_rate = 1.0 / (g.rk4_step * g.steps_per_output as f64);
    let mut out = vec![
        line("name = \"prop\"".into(), Other, "name", true),
        line(
            format!("duration = {}", lit(g.duration)),
            Positive,
            "duration",
            true,
        ),
        line(
            format!("rk4_step = {}", lit(g.rk4_step)),
            Positive,
            "rk4_step",
            false,
        ),
        line(
            format!("output_rate = {}", lit(output_rate)),
            Positive,
            "output_rate",
            false,
        ),
        line("[robot]".into(), Other, "robot", false),
    ];
    for (k, (m, i, c, j)) in g.bodies.iter().enumerate() {
        let at = format!("robot.bodies[{k}] (b{k})");
        out.push(line("[[robot.bodies]]".into(), Other, &at, false));
        out.push(line(
            format!("name = \"b{k}\""),
            Other,
            &format!("{at}.name"),
            true,
        ));
        out.push(line(
            format!("mass = {}", lit(*m)),
            Positive,
            &format!("{at}.mass"),
            true,
        ));
        out.push(line(
            format!("izz = {}", lit(*i)),
            Positive,
            &format!("{at}.izz"),
            true,
        ));
        out.push(line(
            format!("com = {}", arr(c)),
            Array(2),
            &format!("{at}.com"),
            true,
        ));
        out.push(line(
            format!("joint = {}", arr(j)),
            Array(2),
            &format!("{at}.joint"),
            k < g.n,
        ));
    }
    out.push(line("[initial]".into(), Other, "initial", false));
    out.push(line(
        format!("base = {}", arr(&g.base)),
        Array(3),
        "initial.base",
        false,
    ));
    out.push(line(
        format!("base_rate = {}", arr(&g.base_rate)),
        Array(3),
        "initial.base_rate",
        false,
    ));
    out.push(line(
        format!("q = {}", arr(&g.q)),
        Array(g.n),
        "initial.q",
        false,
    ));
    out.push(line(
        format!("dq_deg = {}", arr(&g.dq)),
        Array(g.n),
        "initial.dq_deg",
        false,
    ));
    out.push(line("[[forces]]".into(), Other, "forces[0]", false));
    out.push(line(
        "kind = \"constant\"".into(),
        Other,
        "forces[0].kind",
        true,
    ));
    out.push(line(
        format!("channel = \"{}\"", channel(g.force.0)),
        Other,
        "forces[0].channel",
        true,
    ));
    out.push(line(
        format!("value = {}", lit(g.force.1)),
        Bounded,
        "forces[0].value",
        true,
    ));
    if let Some((t, m, i, c, v)) = g.capture {
        out.push(line("[capture]".into(), Other, "capture", false));
        out.push(line(
            format!("time = {}", lit(t)),
            Positive,
            "capture.time",
            true,
        ));
        out.push(line(
            format!("mass = {}", lit(m)),
            Positive,
            "capture.mass",
            true,
        ));
        out.push(line(
            format!("izz = {}", lit(i)),
            Positive,
            "capture.izz",
            true,
        ));
        out.push(line(
            format!("com = {}", arr(&c)),
            Array(2),
            "capture.com",
            true,
        ));
        out.push(line(
            format!("velocity = {}", arr(&v)),
            Array(3),
            "capture.velocity",
            false,
        ));
    }
    if let Some((seed, r, t, a)) = g.noise {
        out.push(line("[noise]".into(), Other, "noise", false));
        out.push(line(format!("seed = {seed}"), Other, "noise.seed", true));
        out.push(line(
            format!("resolver_sd_deg = {}", lit(r)),
            Sd,
            "noise.resolver_sd_deg",
            false,
        ));
        out.push(line(
            format!("tachometer_sd_deg_s = {}", lit(t)),
            Sd,
            "noise.tachometer_sd_deg_s",
            false,
        ));
        out.push(line(
            format!("accel_sd_ug = {}", lit(a)),
            Sd,
            "noise.accel_sd_ug",
            false,
        ));
    }
    out.push(line("[estimator]".into(), Other, "estimator", false));
    out.push(line(
        "estimate = [\"b0.mass\", \"b1.izz\"]".into(),
        Other,
        "estimator.estimate",
        true,
    ));
    out.push(line(
        format!("p0 = {}", lit(g.p0)),
        Positive,
        "estimator.p0",
        true,
    ));
    out.push(line(
        format!("forgetting = {}", lit(g.forgetting)),
        Positive,
        "estimator.forgetting",
        true,
    ));
    out.push(line(
        format!("prior = {{ \"b1.mass\" = {} }}", lit(g.prior_mass)),
        Other,
        "estimator.prior",
        false,
    ));
    out
}

fn join(lines: &[Line]) -> String {
    lines
        .iter()
        .map(|l| l.text.as_str())
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

fn bad_for(kind: Kind, field: &str, pick: prop::sample::Index) -> Option<String> {
    let list: Vec<String> = match kind {
        Kind::Positive => {
            let mut v = vec![
                "nan", "inf", "-inf", "-1.0", "0.0", "-0.0", "\"\"", "abc", "[1.0]",
            ];
            if field != "estimator.p0" {
                v.push("1e300");
            }
            if field == "estimator.forgetting" {
                v.push("1.5");
            }
            v.into_iter().map(String::from).collect()
        }
        Kind::Bounded => [
            "nan", "inf", "-inf", "1e300", "-1e300", "\"\"", "abc", "true",
        ]
        .map(String::from)
        .to_vec(),
        Kind::Sd => ["nan", "inf", "-1.0", "1e300", "\"\"", "abc"]
            .map(String::from)
            .to_vec(),
        Kind::Array(n) => {
            let with = |bad: &str| {
                let mut v = vec!["0.0".to_string(); n];
                v[n - 1] = bad.to_string();
                format!("[{}]", v.join(", "))
            };
            vec![
                with("nan"),
                with("inf"),
                with("1e300"),
                with("\"x\""),
                format!("[{}]", vec!["0.0"; n + 1].join(", ")),
                format!("[{}]", vec!["0.0"; n - 1].join(", ")),
                "1.0".into(),
            ]
        }
        Kind::Other => return None,
    };
    Some(list[pick.index(list.len())].clone())
}

proptest! {
    #![proptest_config(cases())]

    /// (a) Arbitrary strings never panic; every error names the file.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC*") {
        if let Err(e) = parse(&text) {
            prop_assert!(e.contains(PATH), "{e}");
        }
    }

    /// (a) Random byte edits of a valid scenario never panic; errors name the file.
    #[test]
    fn edited_valid_scenario_never_panics(
        g in gen(),
        edits in common::byte_edits(),
    ) {
        let bytes = common::edited(join(&render(&g)).into_bytes(), &edits);
        if let Err(e) = parse(&String::from_utf8_lossy(&bytes)) {
            prop_assert!(e.contains(PATH), "{e}");
        }
    }

    /// (b) A scenario rendered from random valid parameters parses to exactly those values
    /// and its a-priori model round-trips through `ModelFile::to_toml`.
    #[test]
    fn valid_scenarios_parse_to_their_values(g in gen()) {
        let text = join(&render(&g));
        let s = parse(&text).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(s.robot.n_links(), g.n);
        for (b, (m, i, c, j)) in s.robot.bodies.iter().zip(&g.bodies) {
            prop_assert_eq!(format!("{:?}", (b.mass, b.izz, b.com, b.joint)), format!("{:?}", (m, i, c, j)));
        }
        prop_assert_eq!(s.steps_per_output, g.steps_per_output as u64);
        prop_assert_eq!(format!("{:?}", &s.initial_q[..3]), format!("{:?}", g.base));
        prop_assert_eq!(format!("{:?}", &s.initial_dq[..3]), format!("{:?}", g.base_rate));
        prop_assert_eq!(format!("{:?}", &s.initial_q[3..3 + g.n]), format!("{:?}", g.q));
        prop_assert_eq!(s.capture.is_some(), g.capture.is_some());
        let prior = s.prior_model();
        prop_assert_eq!(prior.robot.bodies[1].mass.to_bits(), g.prior_mass.to_bits());
        let again = shared_types::ModelFile::parse(&prior.to_toml(), Path::new("m.toml")).unwrap();
        prop_assert_eq!(format!("{again:?}"), format!("{prior:?}"));
    }

    /// (c) One targeted mutation (bad value, wrong array length, deleted or duplicated key,
    /// unknown key): an error naming the file and the line or the field; never Ok, no panic.
    #[test]
    fn mutations_are_rejected_naming_line_or_field(
        (g, i, op, pick) in gen().prop_flat_map(|g| {
            let n = render(&g).len();
            (Just(g), 0..n, 0..4u8, any::<prop::sample::Index>())
        })
    ) {
        let mut lines = render(&g);
        let key = lines[i].text.split(" = ").next().unwrap().to_string();
        let (line_no, field) = match op {
            0 => {
                let Some(bad) = bad_for(lines[i].kind, &lines[i].field, pick) else { return Ok(()) };
                lines[i].text = format!("{key} = {bad}");
                if lines[i].field.starts_with("forces[") {
                    // known limit: `kind`-tagged force tables are buffered by serde, so TOML
                    // type errors point at the `[[forces]]` line and do not name the key
                    let table = (0..i).rev().find(|&j| lines[j].text.starts_with('[')).unwrap();
                    (table + 1, lines[i].field.clone())
                } else {
                    (i + 1, lines[i].field.clone())
                }
            }
            1 => {
                if !lines[i].required { return Ok(()) }
                let table = (0..i).rev().find(|&j| lines[j].text.starts_with('[')).map_or(1, |j| j + 1);
                let field = if key == "joint" {
                    format!("{}: missing \"joint\"", lines[i].field.trim_end_matches(".joint"))
                } else {
                    format!("missing field `{key}`")
                };
                lines.remove(i);
                (table, field)
            }
            2 => {
                if lines[i].text.starts_with('[') { return Ok(()) }
                let copy = lines[i].clone();
                lines.insert(i + 1, copy);
                (i + 2, "duplicate key".to_string())
            }
            _ => {
                lines.insert(i + 1, line("colour = 1.0".into(), Kind::Other, "colour", false));
                (i + 2, "colour".to_string())
            }
        };
        let text = join(&lines);
        match parse(&text) {
            Ok(_) => prop_assert!(false, "accepted after op {op} on line {}:\n{text}", i + 1),
            Err(e) => {
                prop_assert!(e.contains(PATH), "{e}");
                // (TOML syntax errors inside a force table still point at their own line)
                let own_line = op == 0 && e.contains(&format!("line {},", i + 1));
                prop_assert!(
                    e.contains(&format!("line {line_no},")) || own_line || e.contains(&field),
                    "error names neither line {line_no} nor {field}:\n{e}\n{text}"
                );
            }
        }
    }
}
