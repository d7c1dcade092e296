//! Deterministic data parallelism: fixed work partitions that do not depend on the number
//! of threads, and a pointer wrapper for writing disjoint parts of one output buffer.

/// A raw pointer that may cross threads. Users guarantee that concurrent writes through it
/// touch disjoint elements.
#[derive(Clone, Copy)]
pub(crate) struct SharedMut(pub(crate) *mut f32);

// SAFETY: only used for writes to provably disjoint index ranges (see each use site).
unsafe impl Send for SharedMut {}
// SAFETY: as above.
unsafe impl Sync for SharedMut {}

impl SharedMut {
    /// The pointer (a method, so closures capture the whole Sync wrapper).
    pub(crate) fn ptr(&self) -> *mut f32 {
        self.0
    }
}

/// Splits `len` items into `parts` contiguous ranges (the last ones may be one shorter).
pub(crate) fn split_ranges(len: usize, parts: usize) -> Vec<std::ops::Range<usize>> {
    let parts = parts.clamp(1, len.max(1));
    let base = len / parts;
    let extra = len % parts;
    let mut out = Vec::with_capacity(parts);
    let mut start = 0;
    for i in 0..parts {
        let l = base + usize::from(i < extra);
        out.push(start..start + l);
        start += l;
    }
    out
}

/// Elementwise `f(i, &mut out[i])` in parallel over fixed chunks.
pub(crate) fn par_for_each_mut(out: &mut [f32], f: impl Fn(usize, &mut f32) + Sync) {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 15;
    out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, chunk)| {
        let base = c * CHUNK;
        for (i, v) in chunk.iter_mut().enumerate() {
            f(base + i, v);
        }
    });
}

/// Sum with 16 interleaved partial sums (vectorisable, and in a fixed order).
pub(crate) fn sum_f32(v: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let chunks = v.chunks_exact(16);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, b) in acc.iter_mut().zip(c) {
            *a += b;
        }
    }
    let mut s = 0.0;
    for a in acc {
        s += a;
    }
    for b in rest {
        s += b;
    }
    s
}
