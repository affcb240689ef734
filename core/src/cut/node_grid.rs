//! The rest-position grid of a mesh's nodes that the conformity checks search for
//! T-junctions (surfaces) and hanging nodes (volumes).

use std::collections::HashMap;

use glam::Vec3;

/// Nodes bucketed by rest position in cubes as wide as a mean edge length.
pub(crate) struct NodeGrid {
    cell: f32,
    cells: HashMap<[i32; 3], Vec<u32>>,
}

impl NodeGrid {
    /// The grid of the nodes `used` (each once, in id order; rest positions `rest`), its
    /// cell the mean rest length of `edges` (at least 1e-12).
    pub(crate) fn new(
        rest: &[Vec3],
        used: impl Iterator<Item = u32>,
        edges: impl ExactSizeIterator<Item = [u32; 2]>,
    ) -> Self {
        let mut used: Vec<u32> = used.collect();
        used.sort_unstable();
        used.dedup();
        let count = edges.len();
        let mut mean = 0.0f32;
        for e in edges {
            mean += (rest[e[0] as usize] - rest[e[1] as usize]).length();
        }
        let cell = (mean / count.max(1) as f32).max(1e-12);
        let mut grid = Self {
            cell,
            cells: HashMap::new(),
        };
        for &n in &used {
            let k = grid.key(rest[n as usize]);
            grid.cells.entry(k).or_default().push(n);
        }
        grid
    }

    /// The cell holding `p`.
    #[inline]
    pub(crate) fn key(&self, p: Vec3) -> [i32; 3] {
        (p / self.cell).floor().as_ivec3().to_array()
    }

    /// The nodes in the cells from `lo` to `hi`, cell by cell (x, then y, then z), each
    /// cell's in id order.
    pub(crate) fn near(&self, lo: [i32; 3], hi: [i32; 3]) -> impl Iterator<Item = u32> + '_ {
        (lo[0]..=hi[0]).flat_map(move |i| {
            (lo[1]..=hi[1]).flat_map(move |j| {
                (lo[2]..=hi[2])
                    .flat_map(move |k| self.cells.get(&[i, j, k]).map_or(&[][..], |v| v).iter().copied())
            })
        })
    }
}
