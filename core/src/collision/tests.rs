//! Tests of the collision module.

mod bvh_tests;
mod data;
mod narrow_tests;
mod proximity_tests;
