//! Property tests of the model file parser (`ModelFile::parse`, INTERFACE.md "Model file"):
//! (a) arbitrary text never panics and every error names the file; (b) model files generated
//! from random valid parameters parse and round-trip bit for bit through `to_toml`; (c) one
//! targeted mutation of a valid file always gives an error naming the file and the line or field.

mod common;

use common::{cases, pos_upto, signed_upto};
use proptest::prelude::*;
use shared_types::{
    ModelFile, RawBody, RawEstimator, RawModelFile, RawPostCapture, MAX_ABS_IZZ, MAX_ABS_LENGTH,
    MAX_ABS_MASS, MAX_BODIES,
};
use std::collections::BTreeMap;
use std::path::Path;

const PATH: &str = "dir with space/mödel.toml";

fn parse(text: &str) -> Result<ModelFile, String> {
    ModelFile::parse(text, Path::new(PATH)).map_err(|e| e.to_string())
}

/// Body names: any characters but '.' and ',', unique by their index suffix.
fn raw_body(k: usize) -> impl Strategy<Value = RawBody> {
    (
        "[^.,]{0,6}",
        pos_upto(MAX_ABS_MASS),
        pos_upto(MAX_ABS_IZZ),
        [signed_upto(MAX_ABS_LENGTH), signed_upto(MAX_ABS_LENGTH)],
        [signed_upto(MAX_ABS_LENGTH), signed_upto(MAX_ABS_LENGTH)],
    )
        .prop_map(move |(prefix, mass, izz, com, joint)| RawBody {
            name: format!("{prefix}{k}"),
            mass,
            izz,
            com,
            joint: Some(joint),
        })
}

fn param_names(bodies: &[RawBody]) -> Vec<String> {
    bodies
        .iter()
        .flat_map(|b| ["mass", "izz"].map(|p| format!("{}.{p}", b.name)))
        .collect()
}

/// A non-empty ordered subset of `all` without repeats.
fn subset(all: Vec<String>) -> impl Strategy<Value = Vec<String>> {
    let n = all.len();
    Just(all)
        .prop_shuffle()
        .prop_flat_map(move |v| (Just(v), 1..=n))
        .prop_map(|(v, k)| v[..k].to_vec())
}

fn raw_model() -> impl Strategy<Value = RawModelFile> {
    (2..=MAX_BODIES)
        .prop_flat_map(|n| (0..n).map(raw_body).collect::<Vec<_>>())
        .prop_flat_map(|bodies| {
            let params = param_names(&bodies);
            let names: Vec<String> = bodies.iter().map(|b| b.name.clone()).collect();
            let post = (
                subset(params.clone()),
                proptest::sample::subsequence(params.clone(), 0..=params.len()).prop_flat_map(
                    |ps| {
                        ps.into_iter()
                            .map(|p| {
                                let max = if p.ends_with(".mass") {
                                    MAX_ABS_MASS
                                } else {
                                    MAX_ABS_IZZ
                                };
                                (Just(p), pos_upto(max))
                            })
                            .collect::<Vec<_>>()
                    },
                ),
                proptest::sample::subsequence(names.clone(), 0..=names.len()).prop_flat_map(|bs| {
                    bs.into_iter()
                        .map(|b| {
                            (
                                Just(b),
                                [signed_upto(MAX_ABS_LENGTH), signed_upto(MAX_ABS_LENGTH)],
                            )
                        })
                        .collect::<Vec<_>>()
                }),
            )
                .prop_map(|(estimate, initial, com)| RawPostCapture {
                    estimate,
                    initial: initial.into_iter().collect::<BTreeMap<_, _>>(),
                    com: com.into_iter().collect::<BTreeMap<_, _>>(),
                });
            (
                Just(bodies),
                "\\PC{0,12}",
                subset(params),
                pos_upto(shared_types::MAX_P0),
                pos_upto(1.0),
                proptest::option::of(post),
                proptest::option::of(noise()),
                proptest::option::of(pos_upto(shared_types::MAX_FORCE_HOLD_S)),
            )
        })
        .prop_map(
            |(bodies, name, estimate, p0, forgetting, post_capture, noise, force_hold_s)| {
                RawModelFile {
                    name,
                    bodies,
                    estimator: RawEstimator {
                        estimate,
                        p0,
                        forgetting,
                        gripper_debounce_samples: None,
                        method: None,
                        force_hold_s,
                        noise,
                        prefilter: None,
                        sensor_range: None,
                        post_capture,
                    },
                }
            },
        )
}

/// `[estimator.noise]` with valid levels.
fn noise() -> impl Strategy<Value = shared_types::NoiseConfig> {
    let sd = || pos_upto(shared_types::MAX_NOISE_SD);
    (sd(), sd(), sd()).prop_map(|(q, dq, ddq)| shared_types::NoiseConfig {
        q,
        dq,
        ddq,
        attitude: None,
    })
}

/// A TOML float literal that reads back to the same f64.
fn lit(v: f64) -> String {
    format!("{v:?}")
}

/// A one-line TOML basic string (the toml crate may choose a multi-line form).
fn string_lit(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 || c as u32 == 0x7f => {
                out.push_str(&format!("\\u{:04X}", c as u32))
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// What a line of a rendered model holds, to aim mutations and know what the error must name.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Other,
    /// positive scalar with an upper limit (mass, izz)
    Positive,
    /// a 2-vector of bounded lengths (com, joint)
    Vector,
    P0,
    Forgetting,
    /// the `estimate = [...]` list
    List,
}

/// One line of a rendered model file: text, kind, and the field path errors use for it.
struct Line {
    text: String,
    kind: Kind,
    field: String,
    /// key = value lines whose removal must be an error
    required: bool,
}

fn render(m: &RawModelFile) -> Vec<Line> {
    let line = |text: String, kind, field: String, required| Line {
        text,
        kind,
        field,
        required,
    };
    let mut out = vec![line(
        format!("name = {}", string_lit(&m.name)),
        Kind::Other,
        "name".into(),
        true,
    )];
    for (k, b) in m.bodies.iter().enumerate() {
        let at = format!("bodies[{k}] ({})", b.name);
        let last = k + 1 == m.bodies.len();
        out.push(line("[[bodies]]".into(), Kind::Other, at.clone(), false));
        out.push(line(
            format!("name = {}", string_lit(&b.name)),
            Kind::Other,
            format!("{at}.name"),
            true,
        ));
        out.push(line(
            format!("mass = {}", lit(b.mass)),
            Kind::Positive,
            format!("{at}.mass"),
            true,
        ));
        out.push(line(
            format!("izz = {}", lit(b.izz)),
            Kind::Positive,
            format!("{at}.izz"),
            true,
        ));
        out.push(line(
            format!("com = [{}, {}]", lit(b.com[0]), lit(b.com[1])),
            Kind::Vector,
            format!("{at}.com"),
            true,
        ));
        if let Some(j) = b.joint {
            out.push(line(
                format!("joint = [{}, {}]", lit(j[0]), lit(j[1])),
                Kind::Vector,
                format!("{at}.joint"),
                !last,
            ));
        }
    }
    let list = |v: &[String]| {
        v.iter()
            .map(|s| string_lit(s))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let e = &m.estimator;
    out.push(line(
        "[estimator]".into(),
        Kind::Other,
        "estimator".into(),
        false,
    ));
    out.push(line(
        format!("estimate = [{}]", list(&e.estimate)),
        Kind::List,
        "estimator.estimate".into(),
        true,
    ));
    out.push(line(
        format!("p0 = {}", lit(e.p0)),
        Kind::P0,
        "estimator.p0".into(),
        true,
    ));
    out.push(line(
        format!("forgetting = {}", lit(e.forgetting)),
        Kind::Forgetting,
        "estimator.forgetting".into(),
        true,
    ));
    if let Some(h) = e.force_hold_s {
        out.push(line(
            format!("force_hold_s = {}", lit(h)),
            Kind::Positive,
            "estimator.force_hold_s".into(),
            false,
        ));
    }
    if let Some(n) = &e.noise {
        out.push(line(
            "[estimator.noise]".into(),
            Kind::Other,
            "estimator.noise".into(),
            false,
        ));
        for (key, v) in [("q", n.q), ("dq", n.dq), ("ddq", n.ddq)] {
            out.push(line(
                format!("{key} = {}", lit(v)),
                Kind::Positive,
                format!("estimator.noise.{key}"),
                true,
            ));
        }
    }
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

/// `format!("{:?}")` tells every f64 apart (including -0.0 from 0.0): a bit-exact comparison.
fn bits<T: std::fmt::Debug>(v: &T) -> String {
    format!("{v:?}")
}

/// Valid raw models without post-capture, so each rendered line is a plain key = value.
fn raw_model_simple() -> impl Strategy<Value = RawModelFile> {
    raw_model().prop_map(|mut m| {
        m.estimator.post_capture = None;
        m
    })
}

#[derive(Debug, Clone)]
enum Mutation {
    /// replace the value of a line by this text
    Replace(usize, &'static str),
    Delete(usize),
    Duplicate(usize),
    UnknownKey(usize),
    /// add an entry to the estimate list
    ListEntry(&'static str),
}

const POSITIVE_BAD: &[&str] = &[
    "nan", "inf", "-inf", "1e300", "-1.0", "0.0", "-0.0", "\"\"", "abc", "true", "\"1.0\"",
    "[1.0]", "1.0.0",
];
const VECTOR_BAD: &[&str] = &[
    "[nan, 0.0]",
    "[0.0, inf]",
    "[-inf, 0.0]",
    "[1e300, 0.0]",
    "[0.0, 1000.5]",
    "[1.0]",
    "[]",
    "[1.0, 2.0, 3.0]",
    "\"\"",
    "[1.0, \"a\"]",
    "1.0",
    "[abc, 1.0]",
];
const FORGETTING_BAD: &[&str] = &["nan", "inf", "0.0", "-0.5", "1.5", "1e300", "\"\"", "abc"];
const P0_BAD: &[&str] = &["nan", "inf", "-inf", "0.0", "-1.0", "\"\"", "abc", "1e999"];
const LIST_BAD: &[&str] = &["\"base\"", "\"nobody.mass\"", "\".mass\"", "\"\"", "1.0"];

fn mutation(n_lines: usize) -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (0..n_lines, any::<prop::sample::Index>()).prop_map(|(i, pick)| {
            // the bad value is chosen from the list for the line's kind in `apply`
            Mutation::Replace(i, ALL_BAD[pick.index(ALL_BAD.len())])
        }),
        1 => (0..n_lines).prop_map(Mutation::Delete),
        1 => (0..n_lines).prop_map(Mutation::Duplicate),
        1 => (0..n_lines).prop_map(Mutation::UnknownKey),
        1 => prop::sample::select(LIST_BAD).prop_map(Mutation::ListEntry),
    ]
}

const ALL_BAD: &[&str] = &["nan", "inf", "1e300", "0.0", "\"\"", "abc", "-1.0", "1.5"];

fn bad_for(kind: Kind, seed: &str) -> Option<&'static str> {
    let list = match kind {
        Kind::Positive => POSITIVE_BAD,
        Kind::Vector => VECTOR_BAD,
        Kind::P0 => P0_BAD,
        Kind::Forgetting => FORGETTING_BAD,
        Kind::List | Kind::Other => return None,
    };
    let h = seed.bytes().fold(0usize, |a, b| a * 31 + b as usize);
    Some(list[h % list.len()])
}

proptest! {
    #![proptest_config(cases())]

    /// (a) Arbitrary strings (any Unicode) never panic; every error names the file.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC*") {
        if let Err(e) = parse(&text) {
            prop_assert!(e.contains(PATH), "{e}");
        }
    }

    /// (a) Arbitrary bytes (decoded lossily, as `load` would reject non-UTF-8 before parse).
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let text = String::from_utf8_lossy(&bytes);
        if let Err(e) = parse(&text) {
            prop_assert!(e.contains(PATH), "{e}");
        }
    }

    /// (a) Random byte edits of a valid model file never panic; errors name the file.
    #[test]
    fn edited_valid_file_never_panics(
        m in raw_model(),
        edits in common::byte_edits(),
    ) {
        let bytes = common::edited(toml::to_string(&m).unwrap().into_bytes(), &edits);
        if let Err(e) = parse(&String::from_utf8_lossy(&bytes)) {
            prop_assert!(e.contains(PATH), "{e}");
        }
    }

    /// (b) A model file serialized from random valid parameters parses to exactly those
    /// values, and `to_toml` of the result parses back to a bit-identical model.
    #[test]
    fn valid_models_round_trip_bit_exact(m in raw_model()) {
        let text = toml::to_string(&m).unwrap();
        let parsed = ModelFile::parse(&text, Path::new(PATH))
            .map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(bits(&parsed.to_raw()), bits(&m));
        let again = ModelFile::parse(&parsed.to_toml(), Path::new(PATH)).unwrap();
        prop_assert_eq!(bits(&again), bits(&parsed));
        // the hand-rendered form (floats as Rust `{:?}`) reads to the same model
        if m.estimator.post_capture.is_none() {
            let mine = ModelFile::parse(&join(&render(&m)), Path::new(PATH)).unwrap();
            prop_assert_eq!(bits(&mine), bits(&parsed));
        }
    }

    /// (b) The last body's joint (tool point) is optional and then reads as [0, 0].
    #[test]
    fn last_joint_is_optional(mut m in raw_model_simple()) {
        m.bodies.last_mut().unwrap().joint = None;
        let parsed = parse(&join(&render(&m))).unwrap();
        prop_assert_eq!(bits(&parsed.robot.bodies.last().unwrap().joint), bits(&[0.0, 0.0]));
    }

    /// (c) One targeted mutation of a valid file: always an error naming the file and the
    /// line (TOML syntax/type errors) or the field path (value checks), never Ok or a panic.
    #[test]
    fn mutations_are_rejected_naming_line_or_field(
        (m, mutation) in raw_model_simple().prop_flat_map(|m| {
            let n = render(&m).len();
            (Just(m), mutation(n))
        })
    ) {
        let mut lines = render(&m);
        let (line_no, field) = match mutation.clone() {
            Mutation::Replace(i, seed) => {
                let Some(bad) = bad_for(lines[i].kind, &format!("{seed}{i}")) else {
                    return Ok(()); // names and headers: covered by other cases
                };
                let key = lines[i].text.split(" = ").next().unwrap().to_string();
                lines[i].text = format!("{key} = {bad}");
                (i + 1, lines[i].field.clone())
            }
            Mutation::Delete(i) => {
                if !lines[i].required {
                    return Ok(());
                }
                // a missing key is reported at the header of the table it is missing from,
                // naming the key: "line N ... [[bodies]] ... missing field `mass`"
                let key = lines[i].text.split(" = ").next().unwrap().to_string();
                let table = (0..i).rev().find(|&j| lines[j].text.starts_with('[')).map_or(1, |j| j + 1);
                let field = if key == "joint" {
                    // optional in TOML (last body), so checked by the validator
                    format!("{}: missing \"joint\"", lines[i].field.trim_end_matches(".joint"))
                } else {
                    format!("missing field `{key}`")
                };
                lines.remove(i);
                (table, field)
            }
            Mutation::Duplicate(i) => {
                if !lines[i].required {
                    return Ok(());
                }
                let copy = Line {
                    text: lines[i].text.clone(),
                    kind: lines[i].kind,
                    field: lines[i].field.clone(),
                    required: true,
                };
                let field = copy.field.clone();
                lines.insert(i + 1, copy);
                (i + 2, field)
            }
            Mutation::UnknownKey(i) => {
                let field = lines[i].field.clone();
                lines.insert(i + 1, Line {
                    text: "colour = 1.0".into(),
                    kind: Kind::Other,
                    field: field.clone(),
                    required: false,
                });
                (i + 2, "colour".into())
            }
            Mutation::ListEntry(bad) => {
                let i = lines.iter().position(|l| l.kind == Kind::List).unwrap();
                let first = lines[i].text.split(" = [").nth(1).unwrap().to_string();
                // listing the first entry again is a duplicate
                lines[i].text = if bad == "\"base\"" {
                    format!("estimate = [{first}, {}", first.trim_end_matches(']'))
                        + "]"
                } else {
                    format!("estimate = [{bad}, {first}")
                };
                (i + 1, "estimator.estimate".into())
            }
        };
        let text = join(&lines);
        match parse(&text) {
            Ok(_) => prop_assert!(false, "accepted after {mutation:?}:\n{text}"),
            Err(e) => {
                prop_assert!(e.contains(PATH), "{e}");
                let names_line = e.contains(&format!("line {line_no}"));
                prop_assert!(
                    names_line || e.contains(&field),
                    "{mutation:?}: error names neither line {line_no} nor {field}:\n{e}\n{text}"
                );
            }
        }
    }
}
