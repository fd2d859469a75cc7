//! The ground monitor's run record and latency accounting, a library so that tests and tools
//! read `run_record.postcard` with the same types the monitor writes it with.

pub mod latency;
pub mod pending;
pub mod record;
