//! Any bytes into `SampleLogReader` (first byte picks the link count): no panic; errors name
//! the file; accepted rows are finite, bounded and strictly increasing in t, and write back
//! and read again bit-identically.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shared_types::{SampleLogReader, SampleLogWriter, MAX_ABS_SAMPLE_VALUE};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Some((&n, rest)) = data.split_first() else {
        return;
    };
    let n_links = (n % 10) as usize; // 0 and 9 are out of range on purpose
    let path = Path::new("fuzz/samples.csv");
    let reader = match SampleLogReader::new(rest, path, n_links) {
        Ok(r) => r,
        Err(e) => {
            assert!(e.to_string().contains("fuzz/samples.csv"));
            return;
        }
    };
    let with_gripper = reader.has_gripper();
    let mut good = Vec::new();
    for row in reader {
        match row {
            Ok(s) => {
                let dof = s.n_dof();
                for v in [s.t]
                    .iter()
                    .chain(&s.q[..dof])
                    .chain(&s.dq[..dof])
                    .chain(&s.ddq[..dof])
                    .chain(&s.tau[..dof])
                {
                    assert!(v.is_finite() && v.abs() <= MAX_ABS_SAMPLE_VALUE);
                }
                if let Some(last) = good.last() {
                    let last: &shared_types::Sample = last;
                    assert!(s.t > last.t);
                }
                good.push(s);
            }
            Err(e) => {
                assert!(e.to_string().contains("fuzz/samples.csv"));
                break;
            }
        }
    }
    let mut w = SampleLogWriter::new(Vec::new(), n_links, with_gripper).unwrap();
    for s in &good {
        w.write(s).unwrap();
    }
    let text = w.finish().unwrap();
    let back: Vec<_> = SampleLogReader::new(&text[..], path, n_links)
        .unwrap()
        .collect::<Result<_, _>>()
        .expect("written log reads back");
    assert_eq!(format!("{back:?}"), format!("{good:?}"));
});
