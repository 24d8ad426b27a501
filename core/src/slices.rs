//! Slice helpers without panicking paths, for code that must link into a no-panic image.
//!
//! `chunks_exact(0)` and `copy_from_slice` on unequal lengths panic; the optimizer removes
//! those checks only when it can prove them, which it often cannot for sizes stored in a
//! validated model. These helpers state the impossible case instead: a zero row length gives no
//! rows, a copy takes the shorter length. Callers have already checked the sizes.
//!
//! Where a caller's validation proves a range in bounds, [`proven`] and [`proven_mut`] take it:
//! a broken invariant stops a debug build (every test runs with debug assertions) instead of
//! turning into a silently short slice, and a release build keeps no panic path (it gets an
//! empty slice, as the code without the check did).

use core::fmt::Debug;
use core::slice::{ChunksExact, ChunksExactMut, SliceIndex};

/// `s[range]`, for a range the caller's validation has proved in bounds (say how in one line
/// at the call). Out of bounds: a debug build stops, a release build gets an empty slice.
#[inline(always)]
#[track_caller]
pub(crate) fn proven<T, R>(s: &[T], range: R) -> &[T]
where
    R: SliceIndex<[T], Output = [T]> + Clone + Debug,
{
    let got = s.get(range.clone());
    debug_assert!(got.is_some(), "validated range {range:?} outside a slice of {}", s.len());
    got.unwrap_or_default()
}

/// [`proven`] for a mutable slice.
#[inline(always)]
#[track_caller]
pub(crate) fn proven_mut<T, R>(s: &mut [T], range: R) -> &mut [T]
where
    R: SliceIndex<[T], Output = [T]> + Clone + Debug,
{
    let len = s.len();
    let got = s.get_mut(range.clone());
    debug_assert!(got.is_some(), "validated range {range:?} outside a slice of {len}");
    got.unwrap_or_default()
}

/// `s.get(i)`, for an index the caller's validation has proved in bounds: a debug build stops
/// where it is not (a release build gets `None`).
#[inline(always)]
#[track_caller]
pub(crate) fn proven_get<T>(s: &[T], i: usize) -> Option<&T> {
    let got = s.get(i);
    debug_assert!(got.is_some(), "validated index {i} outside a slice of {}", s.len());
    got
}

/// `s[i]`, for an index the caller's validation has proved in bounds. Out of bounds: a debug
/// build stops, a release build gets `T::default()`.
#[inline(always)]
#[track_caller]
pub(crate) fn proven_at<T: Copy + Default>(s: &[T], i: usize) -> T {
    let got = s.get(i).copied();
    debug_assert!(got.is_some(), "validated index {i} outside a slice of {}", s.len());
    got.unwrap_or_default()
}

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

#[cfg(test)]
mod tests {
    use super::*;

    /// In bounds, the proven helpers are the plain slice operations.
    #[test]
    fn proven_ranges_are_the_plain_ones() {
        let mut s = [1, 2, 3, 4];
        assert_eq!(proven(&s, 1..3), &[2, 3]);
        assert_eq!(proven(&s, ..0), &[] as &[i32]);
        proven_mut(&mut s, 2..).fill(0);
        assert_eq!(s, [1, 2, 0, 0]);
        assert_eq!(proven_at(&s, 1), 2);
        assert_eq!(proven_get(&s, 3), Some(&0));
    }

    /// Out of bounds, a debug build (every test run) stops instead of a short slice.
    #[test]
    #[cfg(debug_assertions)]
    #[should_panic(expected = "validated range 2..5 outside a slice of 4")]
    fn a_broken_range_stops_a_debug_build() {
        let _ = proven(&[1, 2, 3, 4], 2..5);
    }

    /// The same for an index.
    #[test]
    #[cfg(debug_assertions)]
    #[should_panic(expected = "validated index 4 outside a slice of 4")]
    fn a_broken_index_stops_a_debug_build() {
        let _ = proven_at(&[1, 2, 3, 4], 4);
    }
}
