//! Which work may wait for the UI: the *lanes* of the app's workers.
//!
//! While a joint is dragged, every pointer position asks for a search, a refinement of the
//! first results and some thumbnails. On a machine with few cores that work held the cores the
//! UI thread (and the display server it asks questions of) woke up for, and a frame waited for
//! a core before it could draw. The drag's work is worth less than the frame that shows it:
//! the next pointer position replaces it within a few milliseconds.
//!
//! So the workers have two lanes ([`Lane`]). A drag's work runs on threads of the
//! [`Lane::Drag`] lane, which lower themselves to Linux's idle scheduling class
//! ([`lower_current_thread`]): the kernel runs them only on cores nothing else wants, and a
//! waking UI thread takes their core at once. Everything else (a tap, a release, a file) runs
//! on the [`Lane::Settled`] lane at the normal priority. A thread cannot leave the idle class
//! without privileges, so the lanes are separate threads, not one thread that changes class.
//!
//! Work in the idle class can starve when other programs keep every core busy. So a lane's
//! owner hands a drag's work to the settled lane once the drag lane has been on one piece of
//! work for longer than [`DRAG_LANE_PATIENCE`], and a drag's release is settled work anyway.
//!
//! A starved idle-class thread must never hold what a normal thread waits for (a priority
//! inversion: with two busy programs beside the app, a frame waited up to 1.6 s for an
//! idle-class thread). So:
//! - the settled lane shares no lock with the drag lane, and the UI thread only ever *tries*
//!   the drag lane's locks and goes on without them;
//! - a drag lane's answers reach the UI through a [`HandOver`], a thread of the normal class,
//!   since reading a channel can wait for its writer, and waking the UI takes egui's lock;
//! - a drag lane's thread gives its core up every [`DRAG_LANE_YIELD_INTERVAL`] inside the
//!   core's long loops ([`kamae_core::yielding`]): an idle-class thread that the scheduler has
//!   picked keeps the core until a wake-up, the end of its slice or a timer tick, and a UI thread
//!   already queued behind it waited up to a tick (4 ms at 250 Hz);
//! - the app's binary allocates with mimalloc (on Linux, for the C libraries as well), which
//!   frees a block that another thread allocated without a lock. With glibc's allocator the UI
//!   thread, freeing a drag thread's search results or pixels, waited on the lock of that
//!   thread's arena, which the thread held when it was preempted (seen in `/proc`: the UI
//!   thread in a futex wait on an address 48 bytes into a 64 MiB-aligned mapping, a glibc
//!   arena's lock, while the drag lane's thumbnail thread, in the idle class, waited for a
//!   core). Tests and other binaries that use this library keep their own allocator; only
//!   their frames may then wait.
//!
//! Measured in BENCHMARKS.md, "Shipped: a drag's work in the idle scheduling class".

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Sender, channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

/// A worker lane: the priority its threads run at.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Lane {
    /// Work whose answer the artist waits for (a tap, a release, a loaded file): the normal
    /// priority.
    #[default]
    Settled,
    /// Work for a joint being dragged, replaced by the next pointer position within
    /// milliseconds: the idle scheduling class where there is one.
    Drag,
}

impl Lane {
    /// Both lanes, settled first.
    pub const ALL: [Lane; 2] = [Lane::Settled, Lane::Drag];

    /// The lane's index in [`Lane::ALL`].
    pub fn index(self) -> usize {
        match self {
            Lane::Settled => 0,
            Lane::Drag => 1,
        }
    }
    /// Locks `mutex`, one of this lane's, the way the UI thread may: it waits for a settled
    /// lane's lock and only tries a drag lane's, whose holder may be an idle-class thread that
    /// other programs keep off the cores. `None` when the drag lane's is held, or the lock is
    /// poisoned.
    pub fn lock_from_ui<T>(self, mutex: &Mutex<T>) -> Option<MutexGuard<'_, T>> {
        match self {
            Lane::Settled => mutex.lock().ok(),
            Lane::Drag => mutex.try_lock().ok(),
        }
    }
}

/// How long the drag lane may be on one piece of work before a drag's next work goes to the
/// settled lane instead: several times what a search with its refinement takes on a busy
/// machine (BENCHMARKS.md), so it only moves work when the idle class is starved by other
/// programs.
pub const DRAG_LANE_PATIENCE: Duration = Duration::from_millis(100);

/// How long a lane's waiting thread sleeps before it looks again whether it is told to quit.
/// The UI only tries a drag lane's lock, so the order to quit may come while that lane's thread
/// is between its look and its wait, and the call that wakes it is missed.
pub const QUIT_LOOK_INTERVAL: Duration = Duration::from_secs(1);

/// How often a drag lane's thread gives its core up inside long work
/// ([`kamae_core::yielding`]): the scheduler takes a core from an idle-class thread only at a
/// wake-up, at the end of its slice or at a timer tick (4 ms at 250 Hz), so a UI thread queued
/// behind it waited up to that long. A yield costs under a microsecond when nothing else waits.
pub const DRAG_LANE_YIELD_INTERVAL: Duration = Duration::from_micros(100);

/// Lowers the calling thread to the scheduling class of `lane`: Linux's `SCHED_IDLE` for
/// [`Lane::Drag`], nothing for [`Lane::Settled`]. Where there is no idle class (other systems),
/// or the system refuses, the thread stays as it is and the error says why; the lanes still
/// work, only without the priority. A drag lane's thread also yields its core every
/// [`DRAG_LANE_YIELD_INTERVAL`] inside the core's long loops, in either case.
pub fn lower_current_thread(lane: Lane) -> Result<(), String> {
    match lane {
        Lane::Settled => Ok(()),
        Lane::Drag => {
            kamae_core::yielding::set_thread_yield_interval(Some(DRAG_LANE_YIELD_INTERVAL));
            lower_to_idle()
        }
    }
}

/// Starts a thread named `name` that lowers itself to the class of `lane`
/// ([`lower_current_thread`]) and then runs `work`; `None` if the system cannot start it.
/// Where the class is refused, the thread runs at the normal priority: the lane still works.
pub fn spawn_in_lane(
    name: &str,
    lane: Lane,
    work: impl FnOnce() + Send + 'static,
) -> Option<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name(name.to_owned())
        .spawn(move || {
            let _ = lower_current_thread(lane);
            work();
        })
        .ok()
}

#[cfg(target_os = "linux")]
fn lower_to_idle() -> Result<(), String> {
    use thread_priority::unix::{
        NormalThreadSchedulePolicy, ThreadSchedulePolicy, set_thread_priority_and_policy,
        thread_native_id,
    };
    set_thread_priority_and_policy(
        thread_native_id(),
        thread_priority::ThreadPriority::Min,
        ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle),
    )
    .map_err(|e| format!("the idle scheduling class was refused: {e:?}"))
}

#[cfg(not(target_os = "linux"))]
fn lower_to_idle() -> Result<(), String> {
    Err("no idle scheduling class on this system".to_owned())
}

/// How a lane's thread hands its values to the UI thread: a channel that the UI reads, and a
/// wake function called after each value.
///
/// The settled lane's thread sends and wakes itself. The drag lane's must not: reading a
/// channel can wait for its writer (a receiver that finds a message claimed but not yet
/// written spins until the sender, which may be preempted just then, writes it), and egui's
/// `request_repaint` takes the context's lock. So an idle-class thread only puts its value in a
/// mailbox under a lock that no thread of the normal class but the hand-over's own takes, and
/// the hand-over's thread, of the normal class, moves it to the channel and wakes the UI.
pub struct HandOver<T> {
    sender: Sender<T>,
    wake: Arc<dyn Fn() + Send + Sync>,
    /// The hand-over's thread, for the drag lane; `None` for the settled lane or if the thread
    /// could not be started (then the lane's thread sends and wakes itself).
    relay: Option<Relay<T>>,
}

/// The drag lane's side of a [`HandOver`]'s thread.
struct Relay<T> {
    mailbox: Arc<Mutex<Vec<T>>>,
    /// Wakes the hand-over's thread.
    wakes: Sender<()>,
    /// Cleared by the hand-over's thread when the channel's receiver is gone.
    open: Arc<AtomicBool>,
}

impl<T: Send + 'static> HandOver<T> {
    /// The hand-over for a thread of `lane` that sends to `sender` and wakes the UI with
    /// `wake`. For [`Lane::Drag`] it starts the hand-over's thread (`relay_name`), which moves
    /// every value given to [`HandOver::send`] to `sender` and then calls `wake`, until the
    /// hand-over is dropped or the channel's receiver is.
    pub fn new(
        lane: Lane,
        relay_name: &str,
        sender: Sender<T>,
        wake: impl Fn() + Send + Sync + 'static,
    ) -> HandOver<T> {
        let wake: Arc<dyn Fn() + Send + Sync> = Arc::new(wake);
        let relay = match lane {
            Lane::Settled => None,
            Lane::Drag => Relay::spawn(relay_name, sender.clone(), Arc::clone(&wake)),
        };
        HandOver {
            sender,
            wake,
            relay,
        }
    }

    /// Passes `value` on; never waits for a thread of another class. False once the channel's
    /// receiver is gone (the value is dropped).
    pub fn send(&self, value: T) -> bool {
        let Some(relay) = &self.relay else {
            let sent = self.sender.send(value).is_ok();
            if sent {
                (self.wake)();
            }
            return sent;
        };
        if !relay.open.load(Ordering::SeqCst) {
            return false;
        }
        match relay.mailbox.lock() {
            Ok(mut mailbox) => mailbox.push(value),
            Err(_) => return false,
        }
        relay.wakes.send(()).is_ok()
    }
}

impl<T: Send + 'static> Relay<T> {
    /// Starts the hand-over's thread; `None` if the system cannot start it.
    fn spawn(name: &str, sender: Sender<T>, wake: Arc<dyn Fn() + Send + Sync>) -> Option<Relay<T>> {
        let mailbox: Arc<Mutex<Vec<T>>> = Arc::default();
        let open = Arc::new(AtomicBool::new(true));
        let (wakes, woken) = channel::<()>();
        let (thread_mailbox, thread_open) = (Arc::clone(&mailbox), Arc::clone(&open));
        std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                while woken.recv().is_ok() {
                    while woken.try_recv().is_ok() {}
                    let values = match thread_mailbox.lock() {
                        Ok(mut mailbox) => std::mem::take(&mut *mailbox),
                        Err(_) => break,
                    };
                    if values.into_iter().any(|value| sender.send(value).is_err()) {
                        break;
                    }
                    wake();
                }
                thread_open.store(false, Ordering::SeqCst);
            })
            .ok()?;
        Some(Relay {
            mailbox,
            wakes,
            open,
        })
    }
}

/// Whether the calling thread runs in the idle scheduling class (Linux; false elsewhere).
pub fn current_thread_is_idle() -> bool {
    #[cfg(target_os = "linux")]
    {
        use thread_priority::unix::{
            NormalThreadSchedulePolicy, ThreadSchedulePolicy, thread_schedule_policy,
        };
        matches!(
            thread_schedule_policy(),
            Ok(ThreadSchedulePolicy::Normal(
                NormalThreadSchedulePolicy::Idle
            ))
        )
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drag_lane_thread_yields_inside_long_work_and_a_settled_one_does_not() {
        use kamae_core::yielding::{thread_yield_interval, thread_yields, yield_point};
        use std::time::Instant;
        const WANTED_YIELDS: u64 = 10;
        // Long work, as the core's loops do it: a yield point between pieces, until the
        // thread has yielded `WANTED_YIELDS` times (or for a while, if it never does).
        let in_lane = |lane: Lane, patience: Duration| {
            std::thread::spawn(move || {
                let _ = lower_current_thread(lane);
                let start = Instant::now();
                while thread_yields() < WANTED_YIELDS && start.elapsed() < patience {
                    yield_point();
                }
                (thread_yield_interval(), thread_yields(), start.elapsed())
            })
            .join()
        };
        let drag = in_lane(Lane::Drag, Duration::from_secs(10));
        let settled = in_lane(Lane::Settled, 20 * DRAG_LANE_YIELD_INTERVAL);
        let (Ok(drag), Ok(settled)) = (drag, settled) else {
            panic!("a test thread panicked");
        };
        assert_eq!(drag.0, Some(DRAG_LANE_YIELD_INTERVAL));
        assert_eq!(drag.1, WANTED_YIELDS);
        // Never more often than the interval: each yield waits a whole one since the last.
        assert!(
            drag.2 >= WANTED_YIELDS as u32 * DRAG_LANE_YIELD_INTERVAL,
            "{:?}",
            drag.2
        );
        assert_eq!((settled.0, settled.1), (None, 0));
    }

    #[test]
    fn a_drag_lane_thread_runs_in_the_idle_class_and_a_settled_one_does_not() {
        let drag =
            std::thread::spawn(|| (lower_current_thread(Lane::Drag), current_thread_is_idle()));
        let settled = std::thread::spawn(|| {
            (
                lower_current_thread(Lane::Settled),
                current_thread_is_idle(),
            )
        });
        let (Ok(drag), Ok(settled)) = (drag.join(), settled.join()) else {
            panic!("a test thread panicked");
        };
        assert_eq!(settled, (Ok(()), false));
        if cfg!(target_os = "linux") {
            assert_eq!(drag, (Ok(()), true));
        } else {
            assert!(drag.0.is_err() && !drag.1);
        }
        // The test's own thread is untouched.
        assert!(!current_thread_is_idle());
        // The same through `spawn_in_lane`, which names the thread.
        let (sent, seen) = channel();
        for lane in Lane::ALL {
            let sent = sent.clone();
            let thread = spawn_in_lane("test-lane", lane, move || {
                let name = std::thread::current().name().map(str::to_owned);
                let _ = sent.send((lane, name, current_thread_is_idle()));
            });
            assert!(thread.is_some_and(|t| t.join().is_ok()));
        }
        drop(sent);
        let name = Some("test-lane".to_owned());
        assert_eq!(
            seen.iter().collect::<Vec<_>>(),
            [
                (Lane::Settled, name.clone(), false),
                (Lane::Drag, name, cfg!(target_os = "linux")),
            ]
        );
    }

    #[test]
    fn the_hand_over_passes_values_on_and_wakes_from_a_thread_of_the_normal_class() {
        let (to_ui, values) = channel();
        let (woken, wakes) = channel();
        let hand_over = Arc::new(HandOver::new(
            Lane::Drag,
            "test-hand-over",
            to_ui,
            move || {
                let _ = woken.send((
                    std::thread::current().name().map(str::to_owned),
                    current_thread_is_idle(),
                ));
            },
        ));
        let idle = Arc::clone(&hand_over);
        let thread = std::thread::spawn(move || {
            let _ = lower_current_thread(Lane::Drag);
            (idle.send(1), idle.send(2), current_thread_is_idle())
        });
        let Ok(sent) = thread.join() else {
            panic!("the idle thread panicked");
        };
        assert_eq!(sent, (true, true, cfg!(target_os = "linux")));
        let wait = Duration::from_secs(20);
        assert_eq!(values.recv_timeout(wait), Ok(1));
        assert_eq!(values.recv_timeout(wait), Ok(2));
        assert_eq!(
            wakes.recv_timeout(wait),
            Ok((Some("test-hand-over".to_owned()), false))
        );
        // Once the UI's end is gone, the hand-over says so.
        drop(values);
        let deadline = std::time::Instant::now() + wait;
        while hand_over.send(3) && std::time::Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(!hand_over.send(4));
        // A settled lane's thread sends and wakes itself.
        let (to_ui, values) = channel();
        let (woken, wakes) = channel();
        let settled = HandOver::new(Lane::Settled, "unused", to_ui, move || {
            let _ = woken.send(std::thread::current().name().map(str::to_owned));
        });
        assert!(settled.send(5));
        assert_eq!(values.try_recv(), Ok(5));
        assert_eq!(
            wakes.try_recv(),
            Ok(std::thread::current().name().map(str::to_owned))
        );
        drop(values);
        assert!(!settled.send(6));
    }
}
