//! A file on the host, written through semihosting (QEMU, or a debug probe that forwards it).

#![allow(unsafe_code)]

use crate::board::{nr, syscall};

/// An open host file.
pub struct HostFile {
    fd: usize,
}

impl HostFile {
    /// Creates (truncates) `name`, which must end with a NUL byte.
    pub fn create(name: &'static [u8]) -> Option<HostFile> {
        let len = name.len().checked_sub(1)?;
        if name.last() != Some(&0) {
            return None;
        }
        // SAFETY: SYS_OPEN reads `len` bytes of a NUL-terminated name that lives for the whole
        // program; it has no other effect on this program's memory.
        let fd = unsafe { syscall!(OPEN, name.as_ptr(), nr::open::W_TRUNC_BINARY, len) };
        if fd as isize == -1 { None } else { Some(HostFile { fd }) }
    }

    /// Opens `name` (ending with a NUL byte) for reading.
    pub fn open(name: &'static [u8]) -> Option<HostFile> {
        let len = name.len().checked_sub(1)?;
        if name.last() != Some(&0) {
            return None;
        }
        // SAFETY: as in `create`: SYS_OPEN only reads the NUL-terminated name.
        let fd = unsafe { syscall!(OPEN, name.as_ptr(), nr::open::R_BINARY, len) };
        if fd as isize == -1 { None } else { Some(HostFile { fd }) }
    }

    /// Fills `buf` from the file; false at its end (or a short read) or if the host refused.
    pub fn read_exact(&mut self, buf: &mut [u8]) -> bool {
        // SAFETY: SYS_READ writes at most `buf.len()` bytes into the live, exclusively borrowed
        // `buf` and returns how many it did not write.
        let not_read = unsafe { syscall!(READ, self.fd, buf.as_mut_ptr(), buf.len()) };
        not_read == 0
    }

    /// Writes all of `bytes`; false if the host refused.
    pub fn write_all(&mut self, bytes: &[u8]) -> bool {
        // SAFETY: SYS_WRITE only reads `bytes` (pointer and length of a live slice).
        let not_written = unsafe { syscall!(WRITE, self.fd, bytes.as_ptr(), bytes.len()) };
        not_written == 0
    }

    /// Writes `key=value ` pairs and a newline: a line of text for programs on the host (no
    /// `core::fmt`, which would bring panic paths into the image).
    pub fn write_fields(&mut self, prefix: &[u8], fields: &[(&[u8], u64)]) -> bool {
        let mut ok = self.write_all(prefix);
        for (key, value) in fields {
            ok &= self.write_all(b" ") && self.write_all(key) && self.write_all(b"=");
            ok &= self.write_all(decimal(*value, &mut [0u8; 20]));
        }
        ok && self.write_all(b"\n")
    }
}

/// `v` in decimal, written at the end of `buf` (20 digits hold any u64).
fn decimal(mut v: u64, buf: &mut [u8; 20]) -> &[u8] {
    let mut start = buf.len();
    for slot in buf.iter_mut().rev() {
        // `v % 10` is below 10, so the cast cannot truncate.
        *slot = b'0' + (v % 10) as u8;
        start -= 1;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    buf.get(start..).unwrap_or(&[])
}
