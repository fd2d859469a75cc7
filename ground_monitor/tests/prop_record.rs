//! Property tests of the run-record reader (`record::read_record`): arbitrary bytes never
//! panic; a written record reads back exactly; a record cut anywhere (a monitor killed
//! mid-write) reads back every whole row before the cut, never a wrong one.

use ground_monitor::record::{read_record, Frame, RecordWriter, Row, Totals};
use proptest::prelude::*;

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

fn row(n: usize) -> impl Strategy<Value = Row> {
    (
        any::<u64>(),
        any::<f64>(),
        any::<u8>(),
        any::<u32>(),
        prop::collection::vec(any::<f64>(), n),
        prop::collection::vec(any::<f64>(), n),
        proptest::option::of(prop::collection::vec(any::<f64>(), n)),
        (
            any::<f64>(),
            any::<u64>(),
            any::<u64>(),
            any::<u64>(),
            any::<u64>(),
        ),
    )
        .prop_map(
            |(tick, t, phase, flags, values, sigmas, truth, (res, c, l, s2e, e2e))| Row {
                tick,
                t,
                phase,
                flags,
                not_excited: u128::from(tick.rotate_left(7)) << (tick % 17),
                values,
                sigmas,
                truth,
                residual_norm: res,
                health: res * 0.5,
                compute_ns: c,
                latency_ns: l,
                sensor_to_estimator_ns: s2e,
                end_to_end_ns: e2e,
            },
        )
}

fn rows() -> impl Strategy<Value = Vec<Row>> {
    (1..8usize).prop_flat_map(|n| prop::collection::vec(row(n), 0..12))
}

fn written(rows: &[Row]) -> Vec<u8> {
    let mut w = RecordWriter::new(Vec::new(), 3).unwrap();
    w.write(&Frame::Info {
        model_name: "m".into(),
        names: vec!["a.mass".into()],
    })
    .unwrap();
    for r in rows {
        w.write(&Frame::Row(r.clone())).unwrap();
    }
    w.finish(&Totals {
        rows: rows.len() as u64,
        ..Default::default()
    })
    .unwrap()
}

/// Equality that holds for NaN too (the record is bit-exact).
fn same(a: &Row, b: &Row) -> bool {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    a.tick == b.tick
        && a.t.to_bits() == b.t.to_bits()
        && (a.phase, a.flags) == (b.phase, b.flags)
        && bits(&a.values) == bits(&b.values)
        && bits(&a.sigmas) == bits(&b.sigmas)
        && a.truth.as_deref().map(bits) == b.truth.as_deref().map(bits)
        && a.residual_norm.to_bits() == b.residual_norm.to_bits()
        && a.health.to_bits() == b.health.to_bits()
        && (
            a.compute_ns,
            a.latency_ns,
            a.sensor_to_estimator_ns,
            a.end_to_end_ns,
        ) == (
            b.compute_ns,
            b.latency_ns,
            b.sensor_to_estimator_ns,
            b.end_to_end_ns,
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = read_record(&bytes[..]);
    }

    #[test]
    fn edited_records_never_panic(
        rows in rows(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
    ) {
        let mut bytes = written(&rows);
        for (at, b) in edits {
            let i = at.index(bytes.len());
            bytes[i] = b;
        }
        let _ = read_record(&bytes[..]);
    }

    #[test]
    fn a_record_reads_back_exactly(rows in rows()) {
        let rec = read_record(&written(&rows)[..]).unwrap();
        prop_assert_eq!(rec.rows.len(), rows.len());
        prop_assert!(rec.rows.iter().zip(&rows).all(|(a, b)| same(a, b)));
        prop_assert_eq!(rec.totals.map(|t| t.rows), Some(rows.len() as u64));
        prop_assert_eq!(rec.torn_tail_bytes, 0);
    }

    #[test]
    fn a_record_cut_anywhere_keeps_the_whole_rows_before_the_cut(
        rows in rows(),
        cut in any::<prop::sample::Index>(),
    ) {
        let bytes = written(&rows);
        // cut strictly inside the record, after the header
        let len = 9 + cut.index(bytes.len() - 9);
        match read_record(&bytes[..len]) {
            Ok(rec) => {
                prop_assert!(rec.rows.len() <= rows.len());
                prop_assert!(rec.rows.iter().zip(&rows).all(|(a, b)| same(a, b)));
                prop_assert!(rec.totals.is_none() || len == bytes.len());
            }
            Err(e) => prop_assert!(false, "cut at {len} of {}: {e}", bytes.len()),
        }
    }
}
