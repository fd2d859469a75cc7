//! Property tests of the estimates CSV (`EstimatesTable::load`): arbitrary bytes never panic
//! and errors name the file; `EstimatesCsvWriter` then `load` is bit-exact; a non-number or a
//! short row gives an error naming the line (and the column).

mod common;

use common::{cases, signed_upto};
use proptest::prelude::*;
use shared_types::{EstimatesCsvWriter, EstimatesTable};

fn load(text: &[u8]) -> (String, Result<EstimatesTable, String>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("estimates ä.csv");
    std::fs::write(&path, text).unwrap();
    let r = EstimatesTable::load(&path).map_err(|e| e.to_string());
    (path.display().to_string(), r)
}

fn table() -> impl Strategy<Value = (Vec<String>, Vec<(f64, Vec<f64>)>)> {
    (1..6usize, 0..8usize).prop_flat_map(|(n, rows)| {
        (
            Just((0..n).map(|i| format!("b{i}.mass")).collect::<Vec<_>>()),
            prop::collection::vec(
                (
                    signed_upto(f64::MAX),
                    prop::collection::vec(signed_upto(f64::MAX), n),
                ),
                rows,
            ),
        )
    })
}

fn write(names: &[String], rows: &[(f64, Vec<f64>)]) -> String {
    let mut w = EstimatesCsvWriter::new(Vec::new(), names).unwrap();
    for (t, v) in rows {
        w.write(*t, v).unwrap();
    }
    String::from_utf8(w.finish().unwrap()).unwrap()
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let (path, r) = load(&bytes);
        if let Err(e) = r {
            prop_assert!(e.contains(&path), "{e}");
        }
    }

    #[test]
    fn write_then_load_is_bit_exact((names, rows) in table()) {
        let (_, r) = load(write(&names, &rows).as_bytes());
        let t = r.unwrap();
        prop_assert_eq!(&t.names, &names);
        let back: Vec<(f64, Vec<f64>)> = t.t.iter().copied().zip(t.rows.iter().cloned()).collect();
        prop_assert_eq!(format!("{back:?}"), format!("{rows:?}"));
    }

    #[test]
    fn bad_field_names_line_and_column(
        (names, rows) in table().prop_filter("a row", |(_, r)| !r.is_empty()),
        r in any::<prop::sample::Index>(),
        c in any::<prop::sample::Index>(),
        bad in prop::sample::select(&["abc", "", "1.0.0", "0x1", "--1"][..]),
        drop in any::<bool>(),
    ) {
        let mut lines: Vec<Vec<String>> = write(&names, &rows)
            .lines()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect();
        let r = 1 + r.index(rows.len());
        let c = c.index(names.len() + 1);
        let expect = if drop {
            lines[r].pop();
            format!("line {}: {} fields, header has {}", r + 1, names.len(), names.len() + 1)
        } else {
            lines[r][c] = bad.to_string();
            let col = if c == 0 { "t" } else { names[c - 1].as_str() };
            format!("line {}: column {col}: \"{bad}\" is not a number", r + 1)
        };
        let text: String = lines.iter().map(|l| l.join(",") + "\n").collect();
        let (path, res) = load(text.as_bytes());
        let e = res.unwrap_err();
        prop_assert!(e.contains(&path) && e.contains(&expect), "{e}\nwant {expect}");
    }
}
