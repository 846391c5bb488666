//! An immutable array in memory aligned to 2 MiB and, on Linux x86-64, advised for transparent
//! huge pages (`madvise(MADV_HUGEPAGE)`), so the traversal of a large BVH misses the TLB far
//! less often. Where the advice is refused or unavailable it is an ordinary aligned allocation.

use std::alloc::{alloc, dealloc, handle_alloc_error, Layout};
use std::ptr::NonNull;

const HUGE: usize = 2 << 20;

/// A fixed-length array of plain data, possibly backed by huge pages.
pub(crate) struct HugeSlice<T: Copy> {
    ptr: NonNull<T>,
    len: usize,
    layout: Option<Layout>,
}

// SAFETY: `HugeSlice` owns its elements exactly like a `Box<[T]>`.
unsafe impl<T: Copy + Send> Send for HugeSlice<T> {}
// SAFETY: shared access only reads.
unsafe impl<T: Copy + Sync> Sync for HugeSlice<T> {}

impl<T: Copy> HugeSlice<T> {
    /// A copy of `data`.
    pub(crate) fn from_slice(data: &[T]) -> Self {
        let bytes = std::mem::size_of_val(data);
        if bytes == 0 {
            return HugeSlice {
                ptr: NonNull::dangling(),
                len: data.len(),
                layout: None,
            };
        }
        let big = bytes >= HUGE / 2;
        let align = if big { HUGE } else { std::mem::align_of::<T>() };
        let size = if big {
            bytes.div_ceil(HUGE) * HUGE
        } else {
            bytes
        };
        let Ok(layout) = Layout::from_size_align(size, align) else {
            handle_alloc_error(Layout::new::<T>())
        };
        // SAFETY: `layout` has a non-zero size.
        let raw = unsafe { alloc(layout) };
        let Some(ptr) = NonNull::new(raw as *mut T) else {
            handle_alloc_error(layout)
        };
        if big {
            advise_huge_pages(raw, size);
        }
        // SAFETY: the allocation holds at least `data.len()` elements, is aligned for `T`
        // (2 MiB is a multiple of any `T`'s alignment), and cannot overlap `data`.
        unsafe { std::ptr::copy_nonoverlapping(data.as_ptr(), ptr.as_ptr(), data.len()) };
        HugeSlice {
            ptr,
            len: data.len(),
            layout: Some(layout),
        }
    }
}

impl<T: Copy> std::ops::Deref for HugeSlice<T> {
    type Target = [T];
    #[inline(always)]
    fn deref(&self) -> &[T] {
        // SAFETY: `ptr` points to `len` initialised elements (or is dangling with a zero-size
        // allocation, which is valid for an empty or zero-sized slice).
        unsafe { std::slice::from_raw_parts(self.ptr.as_ptr(), self.len) }
    }
}

impl<T: Copy> Drop for HugeSlice<T> {
    fn drop(&mut self) {
        if let Some(layout) = self.layout {
            // SAFETY: allocated in `from_slice` with this layout.
            unsafe { dealloc(self.ptr.as_ptr() as *mut u8, layout) };
        }
    }
}

/// `madvise(addr, len, MADV_HUGEPAGE)`; failures are ignored (the memory just stays in small
/// pages).
#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
fn advise_huge_pages(addr: *mut u8, len: usize) {
    const SYS_MADVISE: usize = 28;
    const MADV_HUGEPAGE: usize = 14;
    // SAFETY: madvise only changes the paging advice of a range this allocation owns; it
    // reads and writes no user memory. The syscall clobbers rcx and r11 only.
    unsafe {
        std::arch::asm!(
            "syscall",
            inlateout("rax") SYS_MADVISE => _,
            in("rdi") addr,
            in("rsi") len,
            in("rdx") MADV_HUGEPAGE,
            lateout("rcx") _,
            lateout("r11") _,
            options(nostack)
        );
    }
}

#[cfg(not(all(target_os = "linux", target_arch = "x86_64")))]
fn advise_huge_pages(_addr: *mut u8, _len: usize) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copies_small_large_and_empty_arrays() {
        for n in [0usize, 1, 1000, 3 << 20] {
            let v: Vec<u32> = (0..n as u32).collect();
            let h = HugeSlice::from_slice(&v);
            assert_eq!(&*h, &v[..]);
        }
    }
}
