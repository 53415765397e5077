//! Shared pieces of Kamae's fuzz targets: an allocation-capping global allocator, the fixtures
//! the targets parse against, and the database round trip that what a parser accepts must pass.
//!
//! # Why a capping allocator
//! Without a sanitizer (`cargo fuzz run -s none`, the only mode on a stable toolchain) libFuzzer's
//! `-malloc_limit_mb` has no malloc hooks to act on, so an input that makes a parser allocate by
//! an unchecked length field would go unnoticed unless it exhausted the machine. [`Capped`]
//! counts the bytes the Rust code has live and aborts the process (which libFuzzer reports as a
//! crash and saves the input for) when
//! * the bytes live at once exceed [`HARD_CAP_BYTES`] (256 MiB), or
//! * one fuzz run, started with [`Run::start`], grows the live bytes by more than
//!   [`FLOOR_BYTES`] + [`BYTES_PER_INPUT_BYTE`] × the input's length.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

/// Live bytes at which the process aborts, whatever the input.
pub const HARD_CAP_BYTES: usize = 256 << 20;
/// Growth every run may have regardless of its input's size (thread pools, small tables).
pub const FLOOR_BYTES: usize = 256 << 10;
/// Further growth allowed per byte of input.
pub const BYTES_PER_INPUT_BYTE: usize = 64;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static BASE: AtomicUsize = AtomicUsize::new(0);
static LIMIT: AtomicUsize = AtomicUsize::new(usize::MAX);
static INPUT_LEN: AtomicUsize = AtomicUsize::new(0);
static MAX_GROWTH: AtomicUsize = AtomicUsize::new(0);
static ABORTING: AtomicBool = AtomicBool::new(false);

/// The global allocator of every fuzz target: the system allocator plus the caps above.
pub struct Capped;

/// The allocator the fuzz binaries use (they link this crate).
#[global_allocator]
pub static ALLOCATOR: Capped = Capped;

/// Writes `n` in decimal into `buf`, returning the digits; allocation-free.
fn decimal(mut n: usize, buf: &mut [u8; 20]) -> &[u8] {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            return &buf[i..];
        }
    }
}

#[cold]
fn over_budget(live: usize, request: usize) -> ! {
    // Reporting must not allocate: the allocator is not re-entrant, so only fixed byte strings
    // and stack buffers are written.
    ABORTING.store(true, Ordering::SeqCst);
    let (mut a, mut b, mut c, mut d) = ([0u8; 20], [0u8; 20], [0u8; 20], [0u8; 20]);
    let base = BASE.load(Ordering::Relaxed);
    let parts: [&[u8]; 9] = [
        b"\n==kamae-fuzz== runaway allocation: a request of ",
        decimal(request, &mut a),
        b" bytes would make ",
        decimal(live.saturating_sub(base), &mut b),
        b" bytes allocated in this run (input of ",
        decimal(INPUT_LEN.load(Ordering::Relaxed), &mut c),
        b" bytes; limit ",
        decimal(LIMIT.load(Ordering::Relaxed).min(HARD_CAP_BYTES), &mut d),
        b" bytes); aborting\n",
    ];
    let mut err = std::io::stderr().lock();
    for p in parts {
        let _ = err.write_all(p);
    }
    std::process::abort()
}

#[inline]
fn grew(by: usize) {
    let live = LIVE.fetch_add(by, Ordering::Relaxed) + by;
    if ABORTING.load(Ordering::Relaxed) {
        return;
    }
    let growth = live.saturating_sub(BASE.load(Ordering::Relaxed));
    if live > HARD_CAP_BYTES || growth > LIMIT.load(Ordering::Relaxed) {
        over_budget(live, by);
    }
    if growth > MAX_GROWTH.load(Ordering::Relaxed) {
        MAX_GROWTH.store(growth, Ordering::Relaxed);
    }
}

#[inline]
fn shrank(by: usize) {
    LIVE.fetch_sub(by, Ordering::Relaxed);
}

// SAFETY: every method forwards to `System` with the caller's own arguments, so the
// `GlobalAlloc` contract is `System`'s; the wrapper only adds relaxed atomic counting (which
// never allocates) and, when over budget, aborts the process before any memory is handed out.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Capped {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        // SAFETY: forwarded unchanged; the caller upholds `alloc`'s contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        shrank(layout.size());
        // SAFETY: `ptr` came from this allocator, i.e. from `System`, with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            grew(new_size - layout.size());
        } else {
            shrank(layout.size() - new_size);
        }
        // SAFETY: as for `dealloc`; `new_size` is the caller's, valid by `realloc`'s contract.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if p.is_null() {
            // The old block is still live: undo the change.
            if new_size > layout.size() {
                shrank(new_size - layout.size());
            } else {
                LIVE.fetch_add(layout.size() - new_size, Ordering::Relaxed);
            }
        }
        p
    }
}

/// One fuzz run's allocation budget: from [`Run::start`] until it is dropped, the live bytes may
/// grow by at most [`FLOOR_BYTES`] + [`BYTES_PER_INPUT_BYTE`] × the input's length.
pub struct Run(());

impl Run {
    /// Starts the budget of a run over an input of `input_len` bytes.
    pub fn start(input_len: usize) -> Run {
        Run::start_with_floor(input_len, FLOOR_BYTES)
    }

    /// Like [`Run::start`] with a larger fixed allowance, for code whose allocation has a
    /// documented bound that does not depend on the input's size (the `query` protocol's
    /// `k` of up to 10,000 results).
    pub fn start_with_floor(input_len: usize, floor_bytes: usize) -> Run {
        BASE.store(LIVE.load(Ordering::Relaxed), Ordering::Relaxed);
        INPUT_LEN.store(input_len, Ordering::Relaxed);
        MAX_GROWTH.store(0, Ordering::Relaxed);
        LIMIT.store(
            floor_bytes.saturating_add(input_len.saturating_mul(BYTES_PER_INPUT_BYTE)),
            Ordering::Relaxed,
        );
        Run(())
    }

    /// The largest growth of the live bytes so far in this run.
    pub fn max_growth(&self) -> usize {
        MAX_GROWTH.load(Ordering::Relaxed)
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        LIMIT.store(usize::MAX, Ordering::Relaxed);
    }
}

static TALLY_RUNS: AtomicU64 = AtomicU64::new(0);
static TALLY_ACCEPTED: AtomicU64 = AtomicU64::new(0);
static TALLY_REJECTED: AtomicU64 = AtomicU64::new(0);

/// Counts what one run's parsers did with their input (`accepted` results, `rejected` with an
/// error) and prints the totals on stderr at every power of two of runs from 2^16 and every
/// 2^20 runs, as `kamae-fuzz tally: ...` (RELIABILITY.md quotes the last line of a campaign).
pub fn tally(accepted: u64, rejected: u64) {
    let runs = TALLY_RUNS.fetch_add(1, Ordering::Relaxed) + 1;
    let a = TALLY_ACCEPTED.fetch_add(accepted, Ordering::Relaxed) + accepted;
    let r = TALLY_REJECTED.fetch_add(rejected, Ordering::Relaxed) + rejected;
    if (runs >= 1 << 16 && runs.is_power_of_two()) || runs.is_multiple_of(1 << 20) {
        eprintln!("kamae-fuzz tally: {runs} runs: {r} rejected with an error, {a} accepted");
    }
}

/// The hand-written fixtures of `builder/tests/fixtures` the targets parse against.
pub mod fixtures {
    /// The ten-joint skeleton (file units are metres, angles degrees).
    pub const MINI_ASF: &str = include_str!("../../builder/tests/fixtures/mini.asf");
    /// The same skeleton with angles in radians.
    pub const MINI_RAD_ASF: &str = include_str!("../../builder/tests/fixtures/mini_rad.asf");
    /// A CMU-like subject (CMU bone names and units).
    pub const SUBJECT_07_ASF: &str =
        include_str!("../../builder/tests/fixtures/build/subjects/07/07.asf");
    /// A subject in inches with CRLF line endings.
    pub const SUBJECT_12_ASF: &str =
        include_str!("../../builder/tests/fixtures/build/subjects/12/12.asf");
}

/// Checks that whatever a parser accepted can be stored: a database of `skeleton`, `trial` and
/// `poses` (two views) that the library builds must load back from its bytes unchanged. A
/// database the library refuses to build is no failure here (the inputs may be absurd); one it
/// builds but cannot read back is.
pub fn assert_database_round_trip(
    skeleton: &kamae_core::skeleton::Skeleton,
    trial: kamae_core::db::Trial,
    poses: &[kamae_core::db::NewPose],
) {
    use kamae_core::{Database, ViewSet, db::DbMeta};
    if let Ok(db) = Database::new(
        DbMeta::default(),
        ViewSet::grid(2, &[0.0]),
        vec![skeleton.clone()],
        vec![trial],
        poses,
        None,
    ) {
        let back = Database::from_bytes(&db.to_bytes());
        assert!(
            back.as_ref().is_ok_and(|b| *b == db),
            "round trip failed: {back:?}"
        );
    }
}
