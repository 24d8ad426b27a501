//! Slice helpers without panicking paths, for code that must link into a no-panic image.
//!
//! `chunks_exact(0)` and `copy_from_slice` on unequal lengths panic; the optimizer removes
//! those checks only when it can prove them, which it often cannot for sizes stored in a
//! validated model. These helpers state the impossible case instead: a zero row length gives no
//! rows, a copy takes the shorter length. Callers have already checked the sizes.

use core::slice::{ChunksExact, ChunksExactMut};

/// Rows of `n` values (none when `n == 0`).
#[inline(always)]
pub(crate) fn rows<T>(s: &[T], n: usize) -> ChunksExact<'_, T> {
    let s = if n == 0 { s.get(..0).unwrap_or(&[]) } else { s };
    s.chunks_exact(n.max(1))
}

/// Mutable rows of `n` values (none when `n == 0`).
#[inline(always)]
pub(crate) fn rows_mut<T>(s: &mut [T], n: usize) -> ChunksExactMut<'_, T> {
    let s = if n == 0 { s.get_mut(..0).unwrap_or(&mut []) } else { s };
    s.chunks_exact_mut(n.max(1))
}

/// Blocks of at most `n` rows of `width` values (the last may be shorter).
#[inline(always)]
pub(crate) fn blocks<T>(s: &[T], n: usize) -> core::slice::Chunks<'_, T> {
    let s = if n == 0 { s.get(..0).unwrap_or(&[]) } else { s };
    s.chunks(n.max(1))
}

/// Copies `src` into `dst` (the shorter length of the two).
#[inline(always)]
pub(crate) fn copy<T: Copy>(dst: &mut [T], src: &[T]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = *s;
    }
}

/// Mutable blocks of at most `n` values (the last may be shorter; none when `n == 0`).
#[inline(always)]
pub(crate) fn blocks_mut<T>(s: &mut [T], n: usize) -> core::slice::ChunksMut<'_, T> {
    let s = if n == 0 { s.get_mut(..0).unwrap_or(&mut []) } else { s };
    s.chunks_mut(n.max(1))
}
