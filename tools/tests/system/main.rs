//! The integration tests of `incise-tools`, one test binary (STYLE rule 14): each module is
//! one area, run by name (`cargo nextest run -p incise-tools -E 'test(/^two_process::/)'`).
//! The two-process, fault and rollback modules spawn the real `incise` and
//! `incise-haptic-loop` binaries over real iceoryx2 shared memory; Cargo gives their paths
//! only to this package's tests, which is why they live here.

mod common;

mod cli;
mod contact_nodes;
mod cut;
mod embedded_push;
mod extremes;
mod faults;
mod lockstep;
mod loop_wire;
mod patient_tools;
mod replay;
mod rollback;
mod stress;
mod tools;
mod tradeoff;
mod two_process;
mod volume_sim;
mod volume_tools;
