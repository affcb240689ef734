//! Typed indices of the entity kinds an API hands out by id (nodes, springs): plain `u32`
//! newtypes that index the columns of their set directly. Elements (triangles, tets) are
//! addressed by slot. Element slots held across steps carry no generation
//! (see `mesh::elements` for why none is needed).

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
