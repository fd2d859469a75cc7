//! Estimator core (placeholder until the core lands in this commit series).
