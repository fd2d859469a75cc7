//! Buffers that are resident from start-up. A long-running process allocates every bounded
//! buffer at its full capacity when it starts, so its memory does not depend on how far the
//! buffers fill during the run (which depends on how far the process lags, i.e. on machine load).
//!
//! Allocating is not enough: `Vec::with_capacity` and `vec![0; n]` (calloc, lazily mapped zero
//! pages) reserve address space, and a page becomes resident (counted in VmRSS) only when it is
//! first written. [`touch_spare`] writes one byte in every page of a vector's spare capacity, so
//! the whole buffer is resident before the loop starts; [`ResidentWriter`] is a buffered writer
//! whose buffer is made resident that way.

use std::io::Write;
use std::mem::MaybeUninit;

/// The page size of this machine (4096 if it cannot be read).
pub fn page_size() -> usize {
    // SAFETY: sysconf(3) has no preconditions.
    let p = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    usize::try_from(p).ok().filter(|&p| p > 0).unwrap_or(4096)
}

/// Writes every page of `bytes` (volatile writes, so the compiler cannot drop them).
fn touch_uninit(bytes: &mut [MaybeUninit<u8>]) {
    let page = page_size();
    let n = bytes.len();
    if n == 0 {
        return;
    }
    let p = bytes.as_mut_ptr();
    let mut off = 0;
    while off < n {
        // SAFETY: off < n, inside the slice; writing a byte to uninitialised memory is allowed.
        unsafe { std::ptr::write_volatile(p.add(off), MaybeUninit::new(0)) };
        off += page;
    }
    // SAFETY: n - 1 is the slice's last byte.
    unsafe { std::ptr::write_volatile(p.add(n - 1), MaybeUninit::new(0)) };
}

/// Makes every page of `v`'s spare capacity (`len..capacity`) resident. Its contents and length
/// are unchanged.
pub fn touch_spare<T>(v: &mut Vec<T>) {
    let spare = v.spare_capacity_mut();
    let len = std::mem::size_of_val(spare);
    // SAFETY: the spare capacity is `len` bytes of allocated, possibly uninitialised memory,
    // viewed as bytes that stay uninitialised to Rust (MaybeUninit).
    let bytes = unsafe {
        std::slice::from_raw_parts_mut(spare.as_mut_ptr().cast::<MaybeUninit<u8>>(), len)
    };
    touch_uninit(bytes);
}

/// An empty vector with room for `capacity` elements, all of it resident.
pub fn vec_resident<T>(capacity: usize) -> Vec<T> {
    let mut v = Vec::with_capacity(capacity);
    touch_spare(&mut v);
    v
}

/// An empty string with room for `capacity` bytes, all of it resident.
pub fn string_resident(capacity: usize) -> String {
    let mut v = vec_resident::<u8>(capacity);
    v.clear();
    String::from_utf8(v).expect("an empty vector is valid UTF-8")
}

/// A buffered writer with a fixed, resident buffer: what `BufWriter` does, except that the
/// buffer's pages are written at construction (a `BufWriter`'s become resident as output first
/// reaches them). Writes that do not fit go to the inner writer after the buffer is emptied;
/// the buffer never grows.
pub struct ResidentWriter<W: Write> {
    inner: W,
    buf: Vec<u8>,
}

impl<W: Write> ResidentWriter<W> {
    pub fn with_capacity(capacity: usize, inner: W) -> Self {
        ResidentWriter {
            inner,
            buf: vec_resident(capacity.max(1)),
        }
    }

    /// Writes through `buf` (made resident by [`vec_resident`] beforehand, e.g. at start-up,
    /// before the file exists); its capacity is the buffer's, its contents are dropped.
    pub fn with_buffer(mut buf: Vec<u8>, inner: W) -> Self {
        buf.clear();
        if buf.capacity() == 0 {
            buf.reserve_exact(1);
        }
        ResidentWriter { inner, buf }
    }

    fn flush_buf(&mut self) -> std::io::Result<()> {
        if !self.buf.is_empty() {
            self.inner.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }

    /// The buffer's capacity, bytes.
    pub fn capacity(&self) -> usize {
        self.buf.capacity()
    }

    /// Flushes the buffer and returns the inner writer.
    pub fn into_inner(mut self) -> std::io::Result<W> {
        self.flush_buf()?;
        let me = std::mem::ManuallyDrop::new(self);
        // SAFETY: `me` is never used or dropped again: each field is moved out exactly once.
        let (inner, buf) = unsafe { (std::ptr::read(&me.inner), std::ptr::read(&me.buf)) };
        drop(buf);
        Ok(inner)
    }
}

impl<W: Write> Write for ResidentWriter<W> {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        if self.buf.len() + data.len() > self.buf.capacity() {
            self.flush_buf()?;
        }
        if data.len() >= self.buf.capacity() {
            return self.inner.write(data);
        }
        self.buf.extend_from_slice(data);
        Ok(data.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.flush_buf()?;
        self.inner.flush()
    }
}

impl<W: Write> Drop for ResidentWriter<W> {
    fn drop(&mut self) {
        // like BufWriter: what is buffered is written; an error here cannot be reported
        let _ = self.flush_buf();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pages of `[ptr, ptr + len)` that are resident, by mincore(2).
    fn resident_pages(ptr: *const u8, len: usize) -> (usize, usize) {
        let page = page_size();
        let start = ptr as usize / page * page;
        let end = (ptr as usize + len).div_ceil(page) * page;
        let n = (end - start) / page;
        let mut vec = vec![0u8; n];
        // SAFETY: [start, end) are whole pages of one live allocation; vec has one byte per page.
        let r = unsafe { libc::mincore(start as *mut libc::c_void, end - start, vec.as_mut_ptr()) };
        assert_eq!(r, 0, "mincore: {}", std::io::Error::last_os_error());
        (vec.iter().filter(|&&b| b & 1 != 0).count(), n)
    }

    #[test]
    fn a_resident_vector_has_every_page_resident_and_a_plain_one_does_not() {
        // 40 MiB, above glibc's largest mmap threshold (32 MiB): a fresh mapping, untouched
        let n = 40 << 20;
        let plain: Vec<u8> = Vec::with_capacity(n);
        let (r, total) = resident_pages(plain.as_ptr(), n);
        assert!(
            r < total / 2,
            "{r} of {total} pages resident before any write"
        );
        let zeroed = vec![0u64; n / 8];
        let (r, total) = resident_pages(zeroed.as_ptr().cast(), n);
        assert!(r < total / 2, "calloc: {r} of {total} pages resident");

        let v: Vec<u64> = vec_resident(n / 8);
        assert_eq!((v.len(), v.capacity()), (0, n / 8));
        let (r, total) = resident_pages(v.as_ptr().cast(), n);
        assert_eq!(r, total, "every page of the resident vector");

        // the spare part of a partly filled vector
        let mut w = Vec::with_capacity(n);
        w.extend_from_slice(&[7u8; 100]);
        touch_spare(&mut w);
        assert_eq!(&w[..], &[7u8; 100][..], "contents unchanged");
        assert_eq!(
            resident_pages(w.as_ptr(), n).0,
            resident_pages(w.as_ptr(), n).1
        );
        let s = string_resident(n);
        assert!(s.is_empty() && s.capacity() >= n);
        assert_eq!(
            resident_pages(s.as_ptr(), n).0,
            resident_pages(s.as_ptr(), n).1
        );
    }

    #[test]
    fn the_resident_writer_writes_everything_in_order_and_never_grows() {
        let mut w = ResidentWriter::with_capacity(16, Vec::new());
        let mut expected = Vec::new();
        for i in 0..100u8 {
            // 1..40-byte writes, some larger than the buffer
            let chunk: Vec<u8> = (0..(i % 40) + 1).map(|k| i.wrapping_mul(k)).collect();
            w.write_all(&chunk).unwrap();
            expected.extend_from_slice(&chunk);
            assert_eq!(w.capacity(), 16);
        }
        w.flush().unwrap();
        let out = w.into_inner().unwrap();
        assert_eq!(out, expected);
        // dropped without a flush: the buffered bytes are written
        let mut sink = Vec::new();
        {
            let mut w = ResidentWriter::with_capacity(64, &mut sink);
            w.write_all(b"abc").unwrap();
        }
        assert_eq!(sink, b"abc");
    }
}
