//! Cooperative yielding: long work on a low-priority thread gives its core up every so often.
//!
//! A thread can ask ([`set_thread_yield_interval`]) that the long loops it runs (the bitset
//! scan, the view fits of the re-ranking, the refinement of a query's first results, the
//! app's thumbnail renderer) hand their core back to the scheduler at most every so often.
//! The loops call [`yield_point`] between pieces of work of some tens of microseconds; on a
//! thread that did not ask, that is one thread-local read.
//!
//! Why: the app runs a drag's work in Linux's idle scheduling class, so that the UI thread
//! never waits for it. But Linux's fair scheduler (EEVDF, since 6.6) takes a thread from the
//! core only at a wake-up, at the end of its time slice or at a timer tick (every 4 ms at
//! 250 Hz). A UI thread already queued behind a busy core when an idle-class thread is picked
//! (say, because the UI thread had used more than its share) then waits until the next tick:
//! a scheduler trace of the app's drags showed the UI thread waiting 0.5 to 2.6 ms while a
//! drag lane's thread ran, with the other core idle (BENCHMARKS.md, "The app's frames,
//! 2026-12-25, sixteenth session"). A yield every 100 µs lets the scheduler pick again.

use std::cell::Cell;
use std::time::{Duration, Instant};

thread_local! {
    /// The calling thread's interval and the time of its last yield (or of the request).
    static CLOCK: Cell<Option<YieldClock>> = const { Cell::new(None) };
    /// How often the calling thread has yielded at a [`yield_point`].
    static YIELDS: Cell<u64> = const { Cell::new(0) };
}

/// When a thread that yields every `interval` is next due to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct YieldClock {
    interval: Duration,
    last: Instant,
}

impl YieldClock {
    /// A clock that is first due `interval` after `now`.
    pub fn new(interval: Duration, now: Instant) -> Self {
        YieldClock {
            interval,
            last: now,
        }
    }

    /// The interval between yields.
    pub fn interval(&self) -> Duration {
        self.interval
    }

    /// True when a yield is due at `now`: the interval has passed since the last one.
    pub fn is_due(&self, now: Instant) -> bool {
        now.saturating_duration_since(self.last) >= self.interval
    }

    /// Notes a yield at `now`.
    pub fn yielded(&mut self, now: Instant) {
        self.last = now;
    }
}

/// Makes the long loops that the calling thread runs give its core up at most every
/// `interval` ([`yield_point`]), or never again with `None` (the default of every thread).
pub fn set_thread_yield_interval(interval: Option<Duration>) {
    CLOCK.with(|clock| clock.set(interval.map(|i| YieldClock::new(i, Instant::now()))));
}

/// The calling thread's interval between yields, if it asked for one.
pub fn thread_yield_interval() -> Option<Duration> {
    CLOCK.with(|clock| clock.get().map(|c| c.interval()))
}

/// How often the calling thread has yielded at a [`yield_point`] so far.
pub fn thread_yields() -> u64 {
    YIELDS.with(Cell::get)
}

/// Gives the core up ([`std::thread::yield_now`]) if the calling thread asked to
/// ([`set_thread_yield_interval`]) and its interval has passed since its last yield. Call it
/// between pieces of work of some tens of microseconds.
#[inline]
pub fn yield_point() {
    CLOCK.with(|clock| {
        let Some(mut c) = clock.get() else {
            return;
        };
        if c.is_due(Instant::now()) {
            std::thread::yield_now();
            YIELDS.with(|n| n.set(n.get() + 1));
            c.yielded(Instant::now());
            clock.set(Some(c));
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clock_is_due_once_its_interval_has_passed_since_the_last_yield() {
        let start = Instant::now();
        let mut clock = YieldClock::new(Duration::from_micros(100), start);
        assert!(!clock.is_due(start));
        assert!(!clock.is_due(start + Duration::from_micros(99)));
        assert!(clock.is_due(start + Duration::from_micros(100)));
        clock.yielded(start + Duration::from_micros(150));
        assert!(!clock.is_due(start + Duration::from_micros(200)));
        assert!(clock.is_due(start + Duration::from_micros(250)));
        // A clock read before the last yield (another core's clock) is never due.
        assert!(!clock.is_due(start));
    }

    #[test]
    fn only_a_thread_that_asked_yields() {
        let counts = std::thread::spawn(|| {
            assert_eq!(thread_yield_interval(), None);
            for _ in 0..100 {
                yield_point();
            }
            let without = thread_yields();
            set_thread_yield_interval(Some(Duration::ZERO));
            assert_eq!(thread_yield_interval(), Some(Duration::ZERO));
            for _ in 0..100 {
                yield_point();
            }
            let with = thread_yields() - without;
            set_thread_yield_interval(None);
            for _ in 0..100 {
                yield_point();
            }
            (without, with, thread_yields() - without - with)
        })
        .join();
        assert_eq!(counts.ok(), Some((0, 100, 0)));
    }

    #[test]
    fn a_long_interval_yields_rarely() {
        let yields = std::thread::spawn(|| {
            set_thread_yield_interval(Some(Duration::from_secs(3600)));
            for _ in 0..1000 {
                yield_point();
            }
            thread_yields()
        })
        .join();
        assert_eq!(yields.ok(), Some(0));
    }
}
