//! Which parameter combinations of a spatial chain no motion can identify.
//!
//! The regressor is stacked over rich random motion (random attitudes, joint angles, rates and
//! accelerations: `Y theta = tau` holds for any of them, dynamically consistent or not, so its
//! null space over many of them is the structural one), its columns scaled to unit norm, and
//! the right singular vectors of the (numerically) zero singular values are the unidentifiable
//! directions. Following the idea of the Recursive Parameter Nullspace Algorithm (Ros et al.),
//! the chain is also analysed joint by joint, tip to base: the null space of the two bodies
//! around revolute joint k is the regrouping across that joint, and the union over the joints
//! is checked to span the whole chain's null space (the combinations are local to a joint).

use super::kinematics::SpatialGeometry;
use super::regressor::SpatialRegressor;
use nalgebra::DMatrix;
use shared_types::spatial::{parallel_axis, SpatialParam, SpatialRobot, SpatialSample};

/// Singular values below this fraction of the largest (unit-norm columns) count as zero.
pub const NULL_TOLERANCE: f64 = 1.0e-9;
/// Number of random motions stacked.
pub const MOTIONS: usize = 60;

/// One unidentifiable direction: `sum coef * column` over (column index, coefficient), the
/// columns indexing the caller's column list, normalised to a largest |coef| of 1.
#[derive(Debug, Clone, PartialEq)]
pub struct NullDirection {
    pub terms: Vec<(usize, f64)>,
}

impl NullDirection {
    /// `1 link1.m*com_z - 1 link2.m*com_z + ...` with the caller's column names.
    pub fn describe(&self, name: &dyn Fn(usize) -> String) -> String {
        let mut out = String::new();
        for (i, (c, v)) in self.terms.iter().enumerate() {
            let sign = if *v < 0.0 {
                "-"
            } else if i > 0 {
                "+"
            } else {
                ""
            };
            let sep = if i > 0 { " " } else { "" };
            out.push_str(&format!("{sep}{sign}{:.4} {}", v.abs(), name(*c)));
        }
        out
    }
}

/// A small xorshift: the motions are the same on every run.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// The full barycentric regressor (6 + n rows per motion, 10 (n + 1) columns) stacked over
/// [`MOTIONS`] random motions.
pub fn stacked_regressor(robot: &SpatialRobot) -> DMatrix<f64> {
    let g = SpatialGeometry::new(robot);
    let n = robot.n_links();
    let (rows, cols) = (6 + n, robot.n_params());
    let mut reg = SpatialRegressor::new();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut y = DMatrix::zeros(rows * MOTIONS, cols);
    for m in 0..MOTIONS {
        let mut s = SpatialSample::zeroed(n);
        let mut quat = [0.0; 4];
        for x in &mut quat {
            *x = rng.uniform(-1.0, 1.0);
        }
        let norm = quat.iter().map(|x| x * x).sum::<f64>().sqrt();
        for i in 0..4 {
            s.q[3 + i] = quat[i] / norm;
        }
        for k in 0..n {
            s.q[7 + k] = rng.uniform(-3.1, 3.1);
        }
        for i in 0..6 + n {
            s.dq[i] = rng.uniform(-1.0, 1.0);
            s.ddq[i] = rng.uniform(-1.0, 1.0);
        }
        reg.build(&g, &s);
        for r in 0..rows {
            for c in 0..cols {
                y[(m * rows + r, c)] = reg.y[(r, c)];
            }
        }
    }
    y
}

/// Null directions of the given columns of a stacked regressor (column-scaled SVD).
pub fn null_directions(y: &DMatrix<f64>, columns: &[usize]) -> Vec<NullDirection> {
    let mut sub = DMatrix::zeros(y.nrows(), columns.len());
    let mut scale = vec![0.0; columns.len()];
    for (j, &c) in columns.iter().enumerate() {
        let norm = y.column(c).norm();
        if norm == 0.0 {
            // a column no motion excites: the parameter alone is unidentifiable
            scale[j] = 0.0;
            continue;
        }
        scale[j] = 1.0 / norm;
        sub.set_column(j, &(y.column(c) * scale[j]));
    }
    let mut out: Vec<NullDirection> = scale
        .iter()
        .enumerate()
        .filter(|(_, s)| **s == 0.0)
        .map(|(j, _)| NullDirection {
            terms: vec![(j, 1.0)],
        })
        .collect();
    if columns.is_empty() {
        return out;
    }
    let svd = sub.svd(false, true);
    let v_t = svd.v_t.expect("requested");
    let s_max = svd.singular_values.max();
    for (i, s) in svd.singular_values.iter().enumerate() {
        if *s > NULL_TOLERANCE * s_max {
            continue;
        }
        // back to unscaled parameters: theta = S v
        let v: Vec<f64> = (0..columns.len()).map(|j| v_t[(i, j)] * scale[j]).collect();
        if scale.contains(&0.0) && v.iter().all(|x| x.abs() < 1e-14) {
            continue;
        }
        let big = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let terms = v
            .iter()
            .enumerate()
            .filter(|(_, x)| x.abs() > 1e-6 * big)
            .map(|(j, x)| (j, x / big))
            .collect();
        out.push(NullDirection { terms });
    }
    out
}

/// The barycentric column name, `<body>.m`, `<body>.m*com_x`, `<body>.ixx_O`, ...
pub fn barycentric_column_name(robot: &SpatialRobot, column: usize) -> String {
    format!(
        "{}.{}",
        robot.bodies[column / 10].name,
        SpatialParam::ALL[column % 10].barycentric_name()
    )
}

/// The identifiability of a whole chain.
#[derive(Debug, Clone)]
pub struct ChainReport {
    /// unidentifiable directions of all 10 (n + 1) barycentric parameters
    pub chain: Vec<NullDirection>,
    /// per joint k = 1..n: the directions among bodies k - 1 and k (columns of the chain)
    pub per_joint: Vec<Vec<NullDirection>>,
    /// rank of the stacked regressor
    pub rank: usize,
}

/// Analyses the whole chain and each joint (tip to base, as the recursive algorithm does).
pub fn analyse_chain(robot: &SpatialRobot) -> ChainReport {
    let y = stacked_regressor(robot);
    let all: Vec<usize> = (0..robot.n_params()).collect();
    let chain = null_directions(&y, &all);
    let mut per_joint = Vec::new();
    for k in (1..=robot.n_links()).rev() {
        let cols: Vec<usize> = (10 * (k - 1)..10 * (k + 1)).collect();
        let dirs = null_directions(&y, &cols)
            .into_iter()
            .map(|d| NullDirection {
                terms: d.terms.into_iter().map(|(j, v)| (cols[j], v)).collect(),
            })
            .collect();
        per_joint.push(dirs);
    }
    per_joint.reverse();
    ChainReport {
        rank: robot.n_params() - chain.len(),
        chain,
        per_joint,
    }
}

/// The three regroupings across joint k (child k, parent k - 1; joint at r in the parent's
/// frame, unit axis a), as barycentric directions of the whole chain: what the child may gain
/// and the parent lose without changing any generalized force, since the two bodies share the
/// joint's axis:
/// - a point mass at the joint: child m + 1; parent m - 1, m c - r, I_O - S(r);
/// - a first moment along the axis: child m c + a; parent m c - a, I_O - B(r, a), with
///   S(r + s a) = S(r) + s B(r, a) + s^2 S(a);
/// - inertia perpendicular to the axis, S(a) = 1 - a a': child + S(a), parent - S(a).
///
/// `S(c) = |c|^2 1 - c c'`. The tests check these against the numerical null space.
pub fn regroupings(robot: &SpatialRobot, k: usize) -> [(&'static str, Vec<f64>); 3] {
    let b = &robot.bodies[k];
    let (r, a) = (b.joint_pos, b.joint_axis);
    let mut d = [(); 3].map(|_| vec![0.0; robot.n_params()]);
    let (c, p) = (10 * k, 10 * (k - 1));
    d[0][c] = 1.0;
    d[0][p] = -1.0;
    let sr = parallel_axis(r);
    for i in 0..3 {
        d[0][p + 1 + i] = -r[i];
    }
    for j in 0..6 {
        d[0][p + 4 + j] = -sr[j];
    }
    let ra: f64 = (0..3).map(|i| r[i] * a[i]).sum();
    let bilinear = [
        2.0 * ra - 2.0 * r[0] * a[0],
        2.0 * ra - 2.0 * r[1] * a[1],
        2.0 * ra - 2.0 * r[2] * a[2],
        -(r[0] * a[1] + a[0] * r[1]),
        -(r[0] * a[2] + a[0] * r[2]),
        -(r[1] * a[2] + a[1] * r[2]),
    ];
    for i in 0..3 {
        d[1][c + 1 + i] = a[i];
        d[1][p + 1 + i] = -a[i];
    }
    for j in 0..6 {
        d[1][p + 4 + j] = -bilinear[j];
    }
    let sa = parallel_axis(a);
    for j in 0..6 {
        d[2][c + 4 + j] = sa[j];
        d[2][p + 4 + j] = -sa[j];
    }
    let [d0, d1, d2] = d;
    [
        ("a point mass at the joint", d0),
        ("a first moment along the joint axis", d1),
        ("inertia perpendicular to the joint axis", d2),
    ]
}

/// `1 link2.m -1 link1.m -0.8 link1.m*com_x ...` for a chain direction (terms above 1e-12).
pub fn describe_chain_direction(robot: &SpatialRobot, d: &[f64]) -> String {
    let terms = d
        .iter()
        .enumerate()
        .filter(|(_, v)| v.abs() > 1e-12)
        .map(|(c, v)| (c, *v))
        .collect();
    NullDirection { terms }.describe(&|c| barycentric_column_name(robot, c))
}
