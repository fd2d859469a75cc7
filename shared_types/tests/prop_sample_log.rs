//! Property tests of the sample log reader (INTERFACE.md "Sample log"): (a) arbitrary bytes
//! never panic and every error names the file; (b) `SampleLogWriter` then `SampleLogReader`
//! is bit-exact for random valid samples (extreme floats, -0.0, subnormals), also with the
//! columns shuffled, extra columns, padding, CRLF and blank lines; (c) one targeted mutation of
//! a valid log always gives an error naming the line and the column (or the field count).

mod common;

use common::{cases, signed_upto};
use proptest::prelude::*;
use shared_types::{
    header, Sample, SampleLogError, SampleLogReader, SampleLogWriter, MAX_ABS_SAMPLE_VALUE,
    MAX_LINKS,
};
use std::path::Path;

const PATH: &str = "run 7/sämples.csv";

fn read(text: &[u8], n_links: usize) -> Result<Vec<Sample>, SampleLogError> {
    SampleLogReader::new(text, Path::new(PATH), n_links)?.collect()
}

fn value() -> BoxedStrategy<f64> {
    signed_upto(MAX_ABS_SAMPLE_VALUE)
}

/// Valid samples for `n_links` links: strictly increasing t, any valid values.
fn samples() -> impl Strategy<Value = (usize, bool, Vec<Sample>)> {
    (1..=MAX_LINKS, any::<bool>(), 1..12usize)
        .prop_flat_map(|(n, grip, rows)| {
            let dof = 3 + n;
            (
                Just(n),
                Just(grip),
                prop::collection::vec(value(), rows),
                prop::collection::vec(
                    (prop::collection::vec(value(), 4 * dof), any::<bool>()),
                    rows,
                ),
            )
        })
        .prop_map(|(n, grip, mut ts, rows)| {
            ts.sort_by(f64::total_cmp);
            ts.dedup_by(|a, b| a == b); // -0.0 == 0.0: keep one, t strictly increasing
            let dof = 3 + n;
            let samples = ts
                .iter()
                .zip(rows)
                .map(|(&t, (v, g))| {
                    let mut s = Sample::zeroed(n);
                    s.t = t;
                    s.q[..dof].copy_from_slice(&v[..dof]);
                    s.dq[..dof].copy_from_slice(&v[dof..2 * dof]);
                    s.ddq[..dof].copy_from_slice(&v[2 * dof..3 * dof]);
                    s.tau[..dof].copy_from_slice(&v[3 * dof..]);
                    s.gripper = grip && g;
                    s
                })
                .collect();
            (n, grip, samples)
        })
}

fn write(n: usize, grip: bool, samples: &[Sample]) -> String {
    let mut w = SampleLogWriter::new(Vec::new(), n, grip).unwrap();
    for s in samples {
        w.write(s).unwrap();
    }
    String::from_utf8(w.finish().unwrap()).unwrap()
}

/// Debug output tells every f64 apart (including -0.0): a bit-exact comparison.
fn bits<T: std::fmt::Debug>(v: &T) -> String {
    format!("{v:?}")
}

/// A log as a grid of cells (row 0 is the header).
fn grid(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn ungrid(g: &[Vec<String>]) -> String {
    g.iter().map(|r| r.join(",") + "\n").collect()
}

#[derive(Debug, Clone)]
enum Mutation {
    DeleteColumn(prop::sample::Index),
    DuplicateColumn(prop::sample::Index),
    /// (row, column, bad text)
    Replace(prop::sample::Index, prop::sample::Index, &'static str),
    DropLastField(prop::sample::Index),
    ReorderTimes(prop::sample::Index),
    WrongLinkCount(bool),
    BadGripper(prop::sample::Index, &'static str),
}

const BAD_VALUES: &[&str] = &[
    "NaN",
    "nan",
    "inf",
    "-inf",
    "+infinity",
    "",
    " ",
    "1e300",
    "-1e300",
    "1e10",
    "1000000000.5",
    "abc",
    "1.0.0",
    "0x10",
    "1e",
    "--1",
    "½",
    "\"1\"",
];
const BAD_GRIPPER: &[&str] = &["2", "-1", "0.5", "yes", "", "true", "NaN", "01"];

fn mutation() -> impl Strategy<Value = Mutation> {
    use prop::sample::{select, Index};
    prop_oneof![
        1 => any::<Index>().prop_map(Mutation::DeleteColumn),
        1 => any::<Index>().prop_map(Mutation::DuplicateColumn),
        4 => (any::<Index>(), any::<Index>(), select(BAD_VALUES))
            .prop_map(|(r, c, b)| Mutation::Replace(r, c, b)),
        1 => any::<Index>().prop_map(Mutation::DropLastField),
        1 => any::<Index>().prop_map(Mutation::ReorderTimes),
        1 => any::<bool>().prop_map(Mutation::WrongLinkCount),
        1 => (any::<Index>(), select(BAD_GRIPPER)).prop_map(|(r, b)| Mutation::BadGripper(r, b)),
    ]
}

proptest! {
    #![proptest_config(cases())]

    /// (a) Arbitrary bytes never panic; every error names the file.
    #[test]
    fn arbitrary_bytes_never_panic(
        bytes in prop::collection::vec(any::<u8>(), 0..1024),
        n in 0..=MAX_LINKS + 1,
    ) {
        if let Err(e) = read(&bytes, n) {
            let e = e.to_string();
            prop_assert!(e.contains(PATH), "{e}");
        }
    }

    /// (a) A valid header followed by arbitrary text rows never panics; errors name the file.
    #[test]
    fn valid_header_arbitrary_rows_never_panic(
        n in 1..=MAX_LINKS,
        rows in prop::collection::vec("[-0-9.,eEnaifNI \t\r]{0,80}", 0..6),
    ) {
        let text = header(n).join(",") + "\n" + &rows.join("\n");
        if let Err(e) = read(text.as_bytes(), n) {
            let e = e.to_string();
            prop_assert!(e.contains(PATH), "{e}");
        }
    }

    /// (a) Random byte edits of a valid log never panic; errors name the file.
    #[test]
    fn edited_valid_log_never_panics(
        (n, grip, s) in samples(),
        edits in common::byte_edits(),
    ) {
        let bytes = common::edited(write(n, grip, &s).into_bytes(), &edits);
        if let Err(e) = read(&bytes, n) {
            let e = e.to_string();
            prop_assert!(e.contains(PATH), "{e}");
        }
    }

    /// (b) Writer then reader gives bit-identical samples.
    #[test]
    fn write_then_read_is_bit_exact((n, grip, s) in samples()) {
        let text = write(n, grip, &s);
        let back = read(text.as_bytes(), n).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(bits(&back), bits(&s));
    }

    /// (b) Columns in any order, extra columns (any content), padding, CRLF and blank lines
    /// read to the same bit-identical samples.
    #[test]
    fn shuffled_and_extra_columns_read_the_same(
        (n, grip, s) in samples(),
        perm_seed in any::<u64>(),
        extras in prop::collection::vec("[a-z_]{1,8}", 0..4),
        extra_cell in "[^,\r\n]{0,6}",
        pad in prop::sample::select(&["", " ", "\t", "  "][..]),
        crlf in any::<bool>(),
        blank in any::<bool>(),
    ) {
        let mut g = grid(&write(n, grip, &s));
        let known: Vec<String> = g[0].clone();
        for (i, name) in extras.iter().enumerate() {
            let name = format!("x_{name}{i}");
            if known.contains(&name) { continue; }
            for (r, row) in g.iter_mut().enumerate() {
                row.push(if r == 0 { name.clone() } else { extra_cell.clone() });
            }
        }
        // deterministic permutation of the columns from the seed
        let w = g[0].len();
        let mut order: Vec<usize> = (0..w).collect();
        let mut x = perm_seed | 1;
        for i in (1..w).rev() {
            x ^= x << 13; x ^= x >> 7; x ^= x << 17;
            order.swap(i, (x % (i as u64 + 1)) as usize);
        }
        let eol = if crlf { "\r\n" } else { "\n" };
        let mut text = String::new();
        for (r, row) in g.iter().enumerate() {
            let cells: Vec<String> = order.iter().map(|&c| format!("{pad}{}{pad}", row[c])).collect();
            text += &cells.join(",");
            text += eol;
            if blank && r == 1 { text += eol; }
        }
        let back = read(text.as_bytes(), n).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        prop_assert_eq!(bits(&back), bits(&s));
    }

    /// (c) One targeted mutation: always an error naming the file, the line and the column
    /// (or, for a short row, the line and both field counts); never Ok, never a panic.
    #[test]
    fn mutations_are_rejected_naming_line_and_column(
        (n, grip, s) in samples(),
        m in mutation(),
    ) {
        let mut g = grid(&write(n, grip, &s));
        let rows = g.len() - 1;
        let cols = header(n).len(); // required columns are 0..cols in writer order
        let mut n_read = n;
        let expect: Vec<String> = match m.clone() {
            Mutation::DeleteColumn(c) => {
                let c = c.index(cols);
                let name = g[0][c].clone();
                for row in &mut g { row.remove(c); }
                vec!["header: missing column".into(), name]
            }
            Mutation::DuplicateColumn(c) => {
                let c = c.index(g[0].len());
                let name = g[0][c].clone();
                for row in &mut g { let v = row[c].clone(); row.push(v); }
                vec![format!("header: duplicate column \"{name}\"")]
            }
            Mutation::Replace(r, c, bad) => {
                let (r, c) = (1 + r.index(rows), c.index(cols));
                g[r][c] = bad.to_string();
                vec![format!("line {}, column {}: value \"{}\"", r + 1, g[0][c], bad.trim())]
            }
            Mutation::DropLastField(r) => {
                let r = 1 + r.index(rows);
                g[r].pop();
                let w = g[0].len();
                vec![format!("line {}: {} fields, but the header has {w}", r + 1, w - 1)]
            }
            Mutation::ReorderTimes(r) => {
                if rows < 2 { return Ok(()); }
                let r = 1 + r.index(rows - 1);
                let prev = g[r][0].clone();
                g[r + 1][0] = prev.clone();
                vec![format!("line {}, column t: value \"{prev}\": time must increase", r + 2)]
            }
            Mutation::WrongLinkCount(more) => {
                if more && n < MAX_LINKS {
                    n_read = n + 1;
                    vec![format!("header: missing columns q{}", n + 1)]
                } else if n > 1 {
                    n_read = n - 1;
                    vec![format!("header: log has joint columns up to q{n} but the model has {} links", n - 1)]
                } else {
                    n_read = 0;
                    vec!["header: model has 0 links".into()]
                }
            }
            Mutation::BadGripper(r, bad) => {
                if !grip { return Ok(()); }
                let r = 1 + r.index(rows);
                let c = g[0].len() - 1;
                g[r][c] = bad.to_string();
                vec![format!("line {}, column gripper: value \"{bad}\": must be 0 or 1", r + 1)]
            }
        };
        let text = ungrid(&g);
        match read(text.as_bytes(), n_read) {
            Ok(_) => prop_assert!(false, "accepted after {m:?}:\n{text}"),
            Err(e) => {
                let e = e.to_string();
                prop_assert!(e.starts_with(&format!("sample log {PATH}: ")), "{e}");
                for part in &expect {
                    prop_assert!(e.contains(part.as_str()), "{m:?}: error lacks {part:?}:\n{e}\n{text}");
                }
            }
        }
    }
}
