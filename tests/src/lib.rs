//! End-to-end tests of the SpaceGrains twin across crates live in tests/tests/; what they share
//! with the crates' own integration tests (repository root, venv, network namespace, temp dirs,
//! MCAP helpers) is the `testkit` crate.
