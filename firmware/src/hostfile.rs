//! A file on the host, written through semihosting (QEMU, or a debug probe that forwards it).

#![allow(unsafe_code)]

use cortex_m_semihosting::nr;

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
        let fd =
            unsafe { cortex_m_semihosting::syscall!(OPEN, name.as_ptr(), nr::open::W_TRUNC_BINARY, len) };
        if fd as isize == -1 { None } else { Some(HostFile { fd }) }
    }

    /// Writes all of `bytes`; false if the host refused.
    pub fn write_all(&mut self, bytes: &[u8]) -> bool {
        // SAFETY: SYS_WRITE only reads `bytes` (pointer and length of a live slice).
        let not_written =
            unsafe { cortex_m_semihosting::syscall!(WRITE, self.fd, bytes.as_ptr(), bytes.len()) };
        not_written == 0
    }
}
