//! Unit tests of the readers and writers (bad files live in `core/tests/io.rs`).
