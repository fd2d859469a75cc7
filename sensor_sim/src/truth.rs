//! The true inertia parameters of every body at a sample time, and `truth.csv`.

use crate::dynamics::Robot;
use shared_types::{BodyParam, ParamId, RobotModel, Sample, MAX_BODIES};
use std::io::Write;

/// True IPs per body (after capture the outmost link is the lumped arm + payload) and the
/// noise-free sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    pub t: f64,
    pub n_links: usize,
    /// kg
    pub mass: [f64; MAX_BODIES],
    /// kg m^2 about the body's own CoM
    pub izz: [f64; MAX_BODIES],
    /// body-frame CoM (m)
    pub com: [[f64; 2]; MAX_BODIES],
    /// the noise-free sample at `t`
    pub sample: Sample,
}

impl Truth {
    pub fn new(robot: &Robot, sample: Sample) -> Truth {
        Truth {
            t: sample.t,
            n_links: robot.n_links,
            mass: robot.mass,
            izz: robot.izz,
            com: robot.com,
            sample,
        }
    }
    pub const fn n_bodies(&self) -> usize {
        self.n_links + 1
    }

    /// The true value of a reported parameter (mass, izz about the CoM, CoM coordinate).
    pub fn value(&self, id: ParamId) -> f64 {
        match id.param {
            BodyParam::Mass => self.mass[id.body],
            BodyParam::Izz => self.izz[id.body],
            BodyParam::ComX => self.com[id.body][0],
            BodyParam::ComY => self.com[id.body][1],
        }
    }
}

/// `truth.csv`: `t,<body>.mass,<body>.izz,...` for every body, then `<body>.com_x,<body>.com_y`
/// for every body; numbers in shortest round-trip form.
pub struct TruthWriter<W: Write> {
    out: W,
    n_bodies: usize,
}

impl<W: Write> TruthWriter<W> {
    pub fn new(mut out: W, model: &RobotModel) -> std::io::Result<Self> {
        let mut h = String::from("t");
        for b in &model.bodies {
            h.push_str(&format!(",{0}.mass,{0}.izz", b.name));
        }
        for b in &model.bodies {
            h.push_str(&format!(",{0}.com_x,{0}.com_y", b.name));
        }
        writeln!(out, "{h}")?;
        Ok(TruthWriter {
            out,
            n_bodies: model.n_bodies(),
        })
    }

    pub fn write(&mut self, t: &Truth) -> std::io::Result<()> {
        write!(self.out, "{}", t.t)?;
        for k in 0..self.n_bodies {
            write!(self.out, ",{},{}", t.mass[k], t.izz[k])?;
        }
        for k in 0..self.n_bodies {
            write!(self.out, ",{},{}", t.com[k][0], t.com[k][1])?;
        }
        writeln!(self.out)
    }

    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
