//! The paper's two sensitivity studies (PAPER.md claims 5 and 6) as reproducible sweeps, each
//! done twice: the paper's way (the CoM of the outmost arm + debris held known at an assumed
//! value) and with that CoM estimated (barycentric parameters, `estimator_core::barycentric`).
//!
//!     cargo run --release -p estimator_core --example sensitivity -- [--out DIR]
//!
//! On the post-capture cases II (medium debris) and III (heavy) of `deploy/scenarios`, simulated
//! once each by sensor_sim (noise-free) and estimated for every sweep point:
//! - claim 5, known-IP error: the IPs held known (mass and izz of links 1-3) set 5 % off the
//!   truth, every one of the 64 sign patterns; the final error of each unknown, worst over the
//!   patterns. With the CoM estimated its guess is the arm's pre-capture CoM (1, 0) m.
//! - claim 6, CoM error: the assumed CoM of the outmost arm swept over x 1.5-3.5 m, y 0.4-1.2 m
//!   (steps 0.25 m, 0.1 m); the final signed error of every unknown. With the CoM estimated the
//!   assumed CoM is the guess.
//!
//! Writes `known_ip_error.csv` and `com_sweep.csv` into DIR (default `target/sensitivity`) and
//! prints the tables of docs/RESULTS.md. `com_sweep.csv` is the table Figs. 16-17 are drawn
//! from: `cargo run --release -p plots --example paper_figures -- --com-sweep DIR/com_sweep.csv`.

use estimator_core::Estimator;
use sensor_sim::{Scenario, Simulator, Truth};
use shared_types::{BodyParam, ModelFile, ParamId, Sample};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const SCENARIOS: [&str; 2] = ["case2_postcapture_medium", "case3_postcapture_heavy"];
const METHODS: [&str; 2] = ["paper (CoM known)", "CoM estimated"];

/// One simulated scenario: its samples, the truth at the end and its prior model.
struct Data {
    name: &'static str,
    samples: Vec<Sample>,
    truth: Truth,
    prior: ModelFile,
}

fn simulate(name: &'static str) -> Result<Data, Box<dyn std::error::Error>> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(format!("{name}.toml"));
    let sc = Scenario::load(&path)?;
    let mut samples = Vec::new();
    let mut truth = None;
    for o in Simulator::new(&sc)? {
        let o = o?;
        samples.push(o.sample);
        truth = Some(o.truth);
    }
    Ok(Data {
        name,
        samples,
        truth: truth.ok_or("the scenario has no samples")?,
        prior: sc.prior_model(),
    })
}

/// The prior model with link4's CoM at `com`: held known (`estimated` false) or the guess of
/// link4.com_x / link4.com_y added to the unknowns.
fn with_com(prior: &ModelFile, com: [f64; 2], estimated: bool) -> ModelFile {
    let mut m = prior.clone();
    let link4 = m
        .robot
        .body_index("link4")
        .expect("the paper robot has link4");
    m.robot.bodies[link4].com = com;
    if estimated {
        m.estimator
            .estimate
            .push(ParamId::new(link4, BodyParam::ComX));
        m.estimator
            .estimate
            .push(ParamId::new(link4, BodyParam::ComY));
    }
    m
}

/// Final signed relative error of every reported parameter (name, error).
fn final_errors(data: &Data, model: &ModelFile) -> Vec<(String, f64)> {
    let mut est = Estimator::new(model).expect("the sweep's models are valid");
    for s in &data.samples {
        est.step(s).expect("simulated samples are valid");
    }
    est.reported_params()
        .iter()
        .zip(est.estimates())
        .map(|(id, v)| {
            let want = data.truth.value(*id);
            (model.robot.param_name(*id).to_string(), (v - want) / want)
        })
        .collect()
}

/// A relative error as a signed percentage, in exponent form below 0.01 %.
fn pct(e: f64) -> String {
    let p = e * 100.0;
    if p.abs() >= 0.01 {
        format!("{p:+.2} %")
    } else {
        format!("{p:+.1e} %")
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut out = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/sensitivity");
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(args.next().ok_or("--out needs a directory")?),
            other => return Err(format!("unknown argument {other} (usage: [--out DIR])").into()),
        }
    }
    std::fs::create_dir_all(&out)?;
    let data: Vec<Data> = SCENARIOS
        .iter()
        .map(|n| simulate(n))
        .collect::<Result<_, _>>()?;

    // claim 5: the known IPs 5 % off, every sign pattern
    let mut csv = String::from("scenario,method,pattern,parameter,error_pct\n");
    println!("### Claim 5: 5 % error in the IPs held known\n");
    println!("| scenario | method | parameter | worst final error over the 64 patterns |");
    println!("|---|---|---|---|");
    for d in &data {
        let known: Vec<ParamId> = (1..=3)
            .flat_map(|k| [BodyParam::Mass, BodyParam::Izz].map(|p| ParamId::new(k, p)))
            .collect();
        for (mi, method) in METHODS.iter().enumerate() {
            let mut worst: Vec<(String, f64)> = Vec::new();
            for pattern in 0..1u32 << known.len() {
                let mut m = with_com(
                    &d.prior,
                    if mi == 0 {
                        d.prior.robot.bodies[4].com
                    } else {
                        [1.0, 0.0]
                    },
                    mi == 1,
                );
                for (i, id) in known.iter().enumerate() {
                    let sign = if pattern >> i & 1 == 1 { 1.05 } else { 0.95 };
                    let v = m.robot.bodies[id.body].param(id.param) * sign;
                    m.robot.bodies[id.body].set_param(id.param, v);
                }
                let errs = final_errors(d, &m);
                if worst.is_empty() {
                    worst = errs.iter().map(|(n, _)| (n.clone(), 0.0)).collect();
                }
                for ((n, e), w) in errs.iter().zip(worst.iter_mut()) {
                    writeln!(csv, "{},{method},{pattern},{n},{}", d.name, e * 100.0)?;
                    if e.abs() > w.1.abs() {
                        w.1 = *e;
                    }
                }
            }
            for (n, w) in &worst {
                println!("| {} | {method} | {n} | {} |", d.name, pct(*w));
            }
        }
    }
    std::fs::write(out.join("known_ip_error.csv"), csv)?;

    // claim 6: the assumed CoM of the outmost arm swept
    let xs: Vec<f64> = (0..=8).map(|i| 1.5 + 0.25 * f64::from(i)).collect();
    let ys: Vec<f64> = (0..=8).map(|i| f64::from(4 + i) / 10.0).collect();
    let mut csv = String::from("scenario,method,com_x,com_y,parameter,error_pct\n");
    println!("\n### Claim 6: the assumed CoM of the outmost arm swept\n");
    println!("| scenario | method | parameter | final error over the sweep (min .. max) | at (1.5, 0.4) | at (3.5, 1.2) |");
    println!("|---|---|---|---|---|---|");
    for d in &data {
        for (mi, method) in METHODS.iter().enumerate() {
            let mut range: Vec<(String, f64, f64, f64, f64)> = Vec::new();
            for &x in &xs {
                for &y in &ys {
                    let errs = final_errors(d, &with_com(&d.prior, [x, y], mi == 1));
                    if range.is_empty() {
                        range = errs
                            .iter()
                            .map(|(n, _)| (n.clone(), f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0))
                            .collect();
                    }
                    for ((n, e), r) in errs.iter().zip(range.iter_mut()) {
                        let method_key = if mi == 0 {
                            "the paper's way: CoM held at the assumed value"
                        } else {
                            "CoM estimated from the assumed value"
                        };
                        writeln!(csv, "{},{method_key},{x},{y},{n},{}", d.name, e * 100.0)?;
                        r.1 = r.1.min(*e);
                        r.2 = r.2.max(*e);
                        if x == xs[0] && y == ys[0] {
                            r.3 = *e;
                        }
                        if x == xs[xs.len() - 1] && y == ys[ys.len() - 1] {
                            r.4 = *e;
                        }
                    }
                }
            }
            for (n, lo, hi, first, last) in &range {
                println!(
                    "| {} | {method} | {n} | {} .. {} | {} | {} |",
                    d.name,
                    pct(*lo),
                    pct(*hi),
                    pct(*first),
                    pct(*last)
                );
            }
        }
    }
    std::fs::write(out.join("com_sweep.csv"), csv)?;
    eprintln!("tables in {}", out.display());
    Ok(())
}
