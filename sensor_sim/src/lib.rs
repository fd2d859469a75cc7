//! Simulator library.
