//! Scenes: the objects and parameters one simulation runs on, and procedural meshes.

pub mod procedural;
