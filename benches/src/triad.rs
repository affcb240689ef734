//! A STREAM-style triad `a[i] = b[i] + s c[i]` on f32 arrays, for the memory bandwidth
//! the dynamics step is compared against.

use rayon::prelude::*;

/// Three arrays of `len` f32 each.
#[derive(Clone, Debug)]
pub struct Triad {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl Triad {
    /// Arrays of `len` entries (pick `len` so the three exceed the last-level cache
    /// several times).
    pub fn new(len: usize) -> Self {
        Self {
            a: vec![0.0; len],
            b: (0..len).map(|i| i as f32).collect(),
            c: (0..len).map(|i| (i % 7) as f32).collect(),
        }
    }

    /// Bytes one triad moves (read b and c, write a; write-allocate traffic not counted,
    /// as STREAM).
    pub fn bytes(&self) -> usize {
        3 * 4 * self.a.len()
    }

    /// Runs the triad on the current rayon pool (call inside `pool.install`).
    pub fn run(&mut self, s: f32) {
        let (b, c) = (&self.b, &self.c);
        self.a.par_chunks_mut(1 << 16).enumerate().for_each(|(k, chunk)| {
            let o = k << 16;
            let (bb, cc) = (&b[o..o + chunk.len()], &c[o..o + chunk.len()]);
            for ((a, &x), &y) in chunk.iter_mut().zip(bb).zip(cc) {
                *a = x + s * y;
            }
        });
    }

    /// A checksum (keeps the work observable).
    pub fn first(&self) -> f32 {
        self.a[self.a.len() / 2]
    }
}
