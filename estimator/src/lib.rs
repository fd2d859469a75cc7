//! The estimator flight process around [`estimator_core`]: `assembler` turns the five sensor
//! streams into one measurement per tick (pure logic, property-tested), `runtime` is the
//! iceoryx2 loop that feeds the core and publishes estimates, status and info.

pub mod assembler;
pub mod runtime;
