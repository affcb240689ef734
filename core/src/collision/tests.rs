//! Tests of the collision module.

mod narrow_tests;
