//! Any bytes into `SpatialSampleLogReader` (first byte picks the joint count): no panic; errors
//! name the file; accepted rows are finite, bounded, of unit quaternion to the tolerance and
//! strictly increasing in t, and write back and read again bit-identically; each row crosses
//! the sensor messages (`split_spatial_sample` / `join_spatial_frame`) bit-identically.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shared_types::messages::{join_spatial_frame, split_spatial_sample};
use shared_types::spatial::{
    SpatialSample, SpatialSampleLogReader, SpatialSampleLogWriter, QUATERNION_NORM_TOLERANCE,
};
use shared_types::MAX_ABS_SAMPLE_VALUE;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Some((&n, rest)) = data.split_first() else {
        return;
    };
    let n_links = (n % 9) as usize; // 0 and 8 are out of range on purpose
    let path = Path::new("fuzz/spatial_samples.csv");
    let reader = match SpatialSampleLogReader::new(rest, path, n_links) {
        Ok(r) => r,
        Err(e) => {
            assert!(e.to_string().contains("fuzz/spatial_samples.csv"));
            return;
        }
    };
    let with_gripper = reader.has_gripper();
    let mut good: Vec<SpatialSample> = Vec::new();
    for row in reader {
        match row {
            Ok(s) => {
                let (nc, nd) = (s.n_coords(), s.n_dof());
                for v in [s.t]
                    .iter()
                    .chain(&s.q[..nc])
                    .chain(&s.dq[..nd])
                    .chain(&s.ddq[..nd])
                    .chain(&s.tau[..nd])
                {
                    assert!(v.is_finite() && v.abs() <= MAX_ABS_SAMPLE_VALUE);
                }
                let norm = s.q[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
                assert!((norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE);
                if let Some(last) = good.last() {
                    assert!(s.t > last.t);
                }
                let back = join_spatial_frame(&split_spatial_sample(&s), s.t, n_links)
                    .expect("a frame of the same chain joins");
                assert_eq!(format!("{back:?}"), format!("{s:?}"));
                good.push(s);
            }
            Err(e) => {
                assert!(e.to_string().contains("fuzz/spatial_samples.csv"));
                break;
            }
        }
    }
    let mut w = SpatialSampleLogWriter::new(Vec::new(), n_links, with_gripper).unwrap();
    for s in &good {
        w.write(s).unwrap();
    }
    let text = w.finish().unwrap();
    let back: Vec<_> = SpatialSampleLogReader::new(&text[..], path, n_links)
        .unwrap()
        .collect::<Result<_, _>>()
        .expect("written log reads back");
    assert_eq!(format!("{back:?}"), format!("{good:?}"));
});
