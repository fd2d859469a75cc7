//! Any bytes into `ground_monitor::record::read_record`: no panic; a record that reads is
//! written again frame by frame and reads back the same (bit for bit in its rows).
#![no_main]

use ground_monitor::record::{read_record, Frame, RecordWriter};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(rec) = read_record(data) else {
        return;
    };
    let mut w = RecordWriter::new(Vec::new(), rec.layout_version).unwrap();
    if !rec.names.is_empty() || !rec.model_name.is_empty() {
        w.write(&Frame::Info {
            model_name: rec.model_name.clone(),
            names: rec.names.clone(),
        })
        .unwrap();
    }
    for r in &rec.rows {
        w.write(&Frame::Row(r.clone())).unwrap();
    }
    for &(first, last) in &rec.gaps {
        w.write(&Frame::Gap { first, last }).unwrap();
    }
    for &tick in &rec.resumed_at {
        w.write(&Frame::Resumed { tick }).unwrap();
    }
    let bytes = match &rec.totals {
        Some(t) => w.finish(t).unwrap(),
        None => {
            w.flush().unwrap();
            w.into_inner()
        }
    };
    let back = read_record(&bytes[..]).expect("a written record reads back");
    assert_eq!(format!("{:?}", back.rows), format!("{:?}", rec.rows));
    assert_eq!(back.names, rec.names);
    assert_eq!(back.gaps, rec.gaps);
    assert_eq!(back.resumed_at, rec.resumed_at);
    assert_eq!(format!("{:?}", back.totals), format!("{:?}", rec.totals));
    assert_eq!(back.torn_tail_bytes, 0);
});
