//! Records on the wire: postcard frames with a sequence number and a checksum, COBS-framed.
//!
//! A frame is `COBS(postcard(seq: u32, record) ++ crc32(postcard bytes) as 4 LE bytes) ++ 0x00`.
//! COBS removes every zero from the body, so a zero byte always ends a frame and a reader that
//! starts mid-stream, or loses bytes, resynchronises at the next zero. The CRC-32
//! (ISO-HDLC, as zlib's) catches corrupted bodies; the sequence number tells which records are
//! missing. A frame is at most [`MAX_FRAME`] bytes.
//!
//! ```
//! use embex_core::explain::{Method, Record, frame};
//! let r = Record::new(3, Method::DeepShap, 1, &[0.1, 0.7], 0.4, &[0.2, 0.1])?;
//! let mut buf = [0u8; frame::MAX_FRAME];
//! let bytes = frame::encode(42, &r, &mut buf)?;
//! assert_eq!(bytes.last(), Some(&0));
//! let mut scratch = [0u8; frame::MAX_FRAME];
//! let (seq, back) = frame::decode(&bytes[..bytes.len() - 1], &mut scratch)?;
//! assert_eq!((seq, back), (42, r));
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```

use super::Record;
use core::fmt;
use crc::{CRC_32_ISO_HDLC, Crc};

/// Largest encoded frame, terminator included (a full record is about 200 bytes).
pub const MAX_FRAME: usize = 256;

const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);
/// Body bytes before COBS: the worst-case record, its sequence number and the checksum.
const MAX_BODY: usize = MAX_FRAME - 4;

/// Why a frame could not be written or read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FrameError {
    /// The output buffer is too small (give it [`MAX_FRAME`] bytes).
    BufferTooSmall,
    /// The COBS encoding is broken (bytes lost or changed).
    Framing,
    /// Fewer bytes than a sequence number and checksum.
    TooShort,
    /// The checksum does not match the body.
    Checksum,
    /// The checksum matches but the body is not a record, or not a consistent one (an action
    /// past the outputs, a top-k that is not that of the attributions).
    Malformed,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FrameError::BufferTooSmall => "frame buffer too small",
            FrameError::Framing => "broken COBS framing",
            FrameError::TooShort => "frame too short",
            FrameError::Checksum => "checksum mismatch",
            FrameError::Malformed => "checksum matches but the body is not a record",
        })
    }
}

impl core::error::Error for FrameError {}

/// Encodes `record` with sequence number `seq` into `buf`; returns the frame, terminator
/// included.
pub fn encode<'b>(seq: u32, record: &Record, buf: &'b mut [u8]) -> Result<&'b [u8], FrameError> {
    let mut body = [0u8; MAX_BODY];
    // Four bytes of the body stay for the checksum.
    let used = postcard::to_slice(&(seq, record), crate::slices::proven_mut(&mut body, ..MAX_BODY - 4))
        .map_err(|_| FrameError::BufferTooSmall)?
        .len();
    seal(body, used, buf)
}

/// Encodes a record of fixed-width words (the navigation records' `to_words`) with sequence
/// number `seq`: the body is `seq` and each word as 4 little-endian bytes (no varints, so no
/// panic path on the device), then the checksum and COBS as for [`encode`]. At most 61 words.
///
/// ```
/// use embex_core::explain::frame::{self, FrameError};
/// let mut buf = [0u8; frame::MAX_FRAME];
/// let bytes = frame::encode_words(7, &[1, 0, 70_000], &mut buf)?;
/// let body = &bytes[..bytes.len() - 1];
/// let mut scratch = [0u8; frame::MAX_FRAME];
/// assert_eq!(frame::decode_words::<3>(body, &mut scratch)?, (7, [1, 0, 70_000]));
/// assert_eq!(frame::decode_words::<2>(body, &mut scratch), Err(FrameError::Malformed));
/// let mut flipped = body.to_vec();
/// flipped[3] ^= 1;
/// assert!(frame::decode_words::<3>(&flipped, &mut scratch).is_err());
/// assert_eq!(frame::encode_words(0, &[0; 62], &mut buf), Err(FrameError::BufferTooSmall));
/// # Ok::<(), FrameError>(())
/// ```
pub fn encode_words<'b>(seq: u32, words: &[u32], buf: &'b mut [u8]) -> Result<&'b [u8], FrameError> {
    let mut body = [0u8; MAX_BODY];
    let used = 4 * (words.len() + 1);
    if used > MAX_BODY - 4 {
        return Err(FrameError::BufferTooSmall);
    }
    for (chunk, w) in body.chunks_exact_mut(4).zip(core::iter::once(&seq).chain(words)) {
        crate::slices::copy(chunk, &w.to_le_bytes());
    }
    seal(body, used, buf)
}

/// Decodes a frame [`encode_words`] wrote: `(seq, words)`, checksum-checked; a body of other
/// than `N` words is [`FrameError::Malformed`].
pub fn decode_words<const N: usize>(
    encoded: &[u8],
    scratch: &mut [u8],
) -> Result<(u32, [u32; N]), FrameError> {
    let payload = open(encoded, scratch)?;
    if payload.len() != 4 * (N + 1) {
        return Err(FrameError::Malformed);
    }
    let mut words = payload.chunks_exact(4).map(|c| <[u8; 4]>::try_from(c).map_or(0, u32::from_le_bytes));
    let seq = words.next().ok_or(FrameError::Malformed)?;
    let mut out = [0u32; N];
    for (o, w) in out.iter_mut().zip(words) {
        *o = w;
    }
    Ok((seq, out))
}

/// Appends the checksum of `body[..used]`, COBS-encodes it into `buf` and terminates it.
fn seal(mut body: [u8; MAX_BODY], used: usize, buf: &mut [u8]) -> Result<&[u8], FrameError> {
    let crc = CRC32.checksum(crate::slices::proven(&body, ..used));
    crate::slices::copy(body.get_mut(used..used + 4).ok_or(FrameError::BufferTooSmall)?, &crc.to_le_bytes());
    let body = body.get(..used + 4).ok_or(FrameError::BufferTooSmall)?;
    let n = cobs::try_encode(body, buf).map_err(|_| FrameError::BufferTooSmall)?;
    *buf.get_mut(n).ok_or(FrameError::BufferTooSmall)? = 0;
    buf.get(..n + 1).ok_or(FrameError::BufferTooSmall)
}

/// Decodes one frame body (the bytes between two zeros, terminator excluded), using `scratch`
/// ([`MAX_FRAME`] bytes) for the COBS-decoded body. Never returns a record whose checksum
/// failed.
pub fn decode(encoded: &[u8], scratch: &mut [u8]) -> Result<(u32, Record), FrameError> {
    let payload = open(encoded, scratch)?;
    let (value, rest): ((u32, Record), &[u8]) =
        postcard::take_from_bytes(payload).map_err(|_| FrameError::Malformed)?;
    if !rest.is_empty() || !value.1.is_consistent() {
        return Err(FrameError::Malformed);
    }
    Ok(value)
}

/// COBS-decodes a frame body into `scratch` and checks its checksum: the payload.
fn open<'s>(encoded: &[u8], scratch: &'s mut [u8]) -> Result<&'s [u8], FrameError> {
    if encoded.len() > scratch.len() {
        return Err(FrameError::Framing);
    }
    let n = cobs::decode(encoded, scratch).map_err(|_| FrameError::Framing)?;
    let body = scratch.get(..n).ok_or(FrameError::Framing)?;
    if body.len() < 5 {
        return Err(FrameError::TooShort);
    }
    let (payload, crc) = body.split_last_chunk::<4>().ok_or(FrameError::TooShort)?;
    let stored = u32::from_le_bytes(*crc);
    if CRC32.checksum(payload) != stored {
        return Err(FrameError::Checksum);
    }
    Ok(payload)
}
