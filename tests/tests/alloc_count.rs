//! A counting global allocator for this test binary: measures the peak bytes that one closure
//! allocates, on the thread that runs it (so tests running in parallel do not disturb it).
//!
//! The workspace denies `unsafe_code`; implementing [`GlobalAlloc`] needs it, so this one module
//! allows it. The allocator forwards everything to [`System`] unchanged and only keeps
//! per-thread counts.

#![allow(unsafe_code)]
// Test support: a failure to start the pool is a failed test.
#![allow(clippy::expect_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator with per-thread counting.
pub struct Counting;

#[global_allocator]
static ALLOCATOR: Counting = Counting;

thread_local! {
    // `const` initialisers without destructors: reading them never allocates nor registers a
    // destructor, so the allocator may touch them (through `try_with`, which fails quietly on a
    // thread being torn down).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn count(delta: isize) {
    let _ = COUNTING.try_with(|on| {
        if on.get() {
            let _ = LIVE.try_with(|live| {
                let now = live.get() + delta;
                live.set(now);
                let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
            });
        }
    });
}

// SAFETY: every method forwards its arguments unchanged to `System`, so `System`'s guarantees
// hold; the counting touches only `const`-initialised thread-locals of plain integers, which
// neither allocate nor unwind.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout.size() as isize);
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract; forwarded as is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count(layout.size() as isize);
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        count(-(layout.size() as isize));
        // SAFETY: `ptr` was allocated by `System` (through this wrapper) with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(new_size as isize - layout.size() as isize);
        // SAFETY: as for `dealloc`; `new_size` is valid by `realloc`'s contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` on the current thread and returns its result and the peak of the bytes it had
/// allocated at once (counting only this thread's allocations).
pub fn peak_bytes<R>(f: impl FnOnce() -> R) -> (R, usize) {
    LIVE.with(|l| l.set(0));
    PEAK.with(|p| p.set(0));
    COUNTING.with(|c| c.set(true));
    let result = f();
    COUNTING.with(|c| c.set(false));
    (result, PEAK.with(|p| p.get()).max(0) as usize)
}

/// Like [`peak_bytes`], inside a one-thread rayon pool, so that the parallel loops of the code
/// under test run on the measured thread too.
pub fn peak_bytes_single_threaded<R: Send>(f: impl FnOnce() -> R + Send) -> (R, usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    pool.install(|| peak_bytes(f))
}
