//! Typed indices for every entity kind, and generational handles for anything held
//! across frames.
//!
//! Ids are plain `u32` newtypes: they index the columns of their set directly. A
//! [`Handle`] adds the slot's generation, so a handle kept by a tool (its last-hit
//! primitive, say) is detected as stale once the slot is freed by a cut and reused.

use serde::{Deserialize, Serialize};

/// Sentinel index meaning "none" in every id column (`u32::MAX`).
pub const INVALID: u32 = u32::MAX;

macro_rules! typed_id {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
        #[repr(transparent)]
        pub struct $name(pub u32);

        impl $name {
            /// The sentinel id (`u32::MAX`): "no such entity".
            pub const INVALID: Self = Self(INVALID);

            /// The id of the entity at `index`.
            #[inline]
            pub fn new(index: usize) -> Self {
                debug_assert!(index < INVALID as usize);
                Self(index as u32)
            }

            /// The index of this id in its set's columns.
            #[inline]
            pub fn index(self) -> usize {
                self.0 as usize
            }

            /// Whether this id is not the sentinel.
            #[inline]
            pub fn is_valid(self) -> bool {
                self.0 != INVALID
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{}#{}", stringify!($name), self.0)
            }
        }
    };
}

typed_id!(
    /// A node (mass point) of a deformable object.
    NodeId
);
typed_id!(
    /// A spring of a deformable object.
    SpringId
);
typed_id!(
    /// A triangle of a surface, a layer, or a volume's boundary.
    TriId
);
typed_id!(
    /// A tetrahedron of a volume.
    TetId
);
typed_id!(
    /// A unique edge of an object's topology.
    EdgeId
);
typed_id!(
    /// A unique triangular face of a volume's topology.
    FaceId
);
typed_id!(
    /// A deformable object of a scene.
    ObjectId
);
typed_id!(
    /// A tool of a scene.
    ToolId
);

/// A generational handle to a slot of a set with free slots (triangles, tetrahedra).
///
/// Valid while the slot's generation equals `generation`; a removal bumps the slot's
/// generation, so handles held across a cut go stale instead of aliasing new elements.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Handle {
    /// Slot index.
    pub index: u32,
    /// Generation of the slot when the handle was taken.
    pub generation: u32,
}
