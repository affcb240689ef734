//! Disjoint sets over `0..n` (union–find with path halving), for counting and labelling
//! connected pieces: of a mesh after a cut, of a node's fan or star around cut faces.
//!
//! The root of a set is fixed by the unions alone (`union(a, b)` hangs `a`'s root under
//! `b`'s), never by the order of `find` calls, so callers that order pieces by root get the
//! same order on every run.

/// Disjoint sets of the indices `0..n`.
#[derive(Clone, Debug)]
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    /// `n` singleton sets.
    pub fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
        }
    }

    /// The root of `i`'s set (halving the path on the way).
    pub fn find(&mut self, mut i: u32) -> u32 {
        while self.parent[i as usize] != i {
            let grandparent = self.parent[self.parent[i as usize] as usize];
            self.parent[i as usize] = grandparent;
            i = grandparent;
        }
        i
    }

    /// Joins the sets of `a` and `b` (`a`'s root goes under `b`'s); whether they were apart.
    pub fn union(&mut self, a: u32, b: u32) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra as usize] = rb;
        }
        ra != rb
    }

    /// Number of sets among the indices `keep` accepts.
    pub fn count_roots(&mut self, keep: impl Fn(u32) -> bool) -> usize {
        (0..self.parent.len() as u32)
            .filter(|&i| keep(i) && self.find(i) == i)
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::UnionFind;

    #[test]
    fn unions_join_sets_and_roots_follow_the_unions_only() {
        let mut uf = UnionFind::new(6);
        assert!(uf.union(0, 1));
        assert!(uf.union(2, 1));
        assert!(!uf.union(0, 2));
        assert!(uf.union(4, 5));
        // 1 is the root of {0, 1, 2} (each union hung the first root under the second).
        assert_eq!((uf.find(0), uf.find(2), uf.find(1)), (1, 1, 1));
        assert_eq!(uf.find(5), 5);
        assert_eq!(uf.count_roots(|_| true), 3); // {0,1,2}, {3}, {4,5}
        assert_eq!(uf.count_roots(|i| i != 3), 2);
    }
}
