//! The search orchestration: which search runs when, on the search worker, and which answer is
//! shown.
//!
//! [`run_search`] is a pure function of the database, the sketch and the search settings. It
//! runs on the [`SearchWorker`], never on the UI thread: the UI hands it a [`SearchRequest`] and
//! later takes a [`SearchAnswer`] back. The worker holds a single "latest request" slot, so a
//! newer sketch replaces every request not yet started, and it wakes the UI
//! (`egui::Context::request_repaint`) when an answer is ready, so the answer is painted without
//! further input. It has a long-lived thread for each [`Lane`]: a drag's requests are answered
//! in the idle scheduling class, so that they never keep a core from the frame that shows them,
//! and every other request at the normal priority ([`crate::priority`]).
//!
//! Every change of the sketch, the search settings or the database bumps the
//! [`SearchState::revision`]; requests and answers carry it, and the database generation, so an
//! old answer never replaces a newer one and an answer computed on a database no longer in use
//! is dropped.
//!
//! The score histogram (the results panel's plot) counts every feature's score, which on a
//! large library costs several times the search itself: the bit search skips the groups of
//! poses that cannot enter the results, the count cannot. So the worker answers with the
//! results first ([`HistogramState::Pending`]) and then, unless a newer request is waiting,
//! counts the histogram exactly and sends the same answer again with it
//! ([`HistogramState::Counted`]). The search's time ([`SearchOutcome::elapsed`]) does not
//! include the count. While a joint is dragged the worker first waits
//! [`HISTOGRAM_REST_WHILE_DRAGGING`] for the next position, and counts only when none comes:
//! a drag's every step supersedes the last, so a count started between two steps would be
//! given up half done, and on a large library those half counts cost as much of the cores as
//! the searches themselves (BENCHMARKS.md, "Shipped: the histogram waits for the pen to rest").
//!
//! The worker's job is "answer a [`SearchRequest`] with a [`SearchAnswer`]": [`answer_request`] runs
//! the search and then, with "Follow drawing" on ([`SearchSettings::follow_drawing`]) and the
//! results re-ranked, refines the first [`REFINED_RESULT_COUNT`] of them against the sketch
//! ([`refine_outcome`]). Both are one answer with the request's revision, so a newer sketch
//! supersedes a refinement exactly as it does a search, and the refinement stays outside the
//! search function that tests replace.
//!
//! Tests and scripts that need the answer right after a frame use [`SearchMode::Blocking`]: the
//! same worker answers, but [`SearchState::refresh`] waits for the answer to the newest
//! request. The product uses [`SearchMode::Background`] and never waits.

use crate::persist::SearchSettings;
use crate::priority::{DRAG_LANE_PATIENCE, HandOver, Lane, QUIT_LOOK_INTERVAL, spawn_in_lane};
use crate::sketch::SketchModel;
use kamae_core::fit::{FittedHit, RerankOptions, fit_view, search_and_rerank};
use kamae_core::refine::{
    REFINED_RESULT_COUNT, RefineOptions, Refinement, refine_hits, refine_stored,
};
use kamae_core::search::{HISTOGRAM_BINS, SearchResult};
use kamae_core::{Database, QueryOptions, SearchOptions, Sketch, View};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Longest [`SearchMode::Blocking`] waits for an answer before it gives up on the worker.
pub const BLOCKING_TIMEOUT: Duration = Duration::from_secs(60);
/// One search's results.
#[derive(Clone, Debug)]
pub struct SearchOutcome {
    /// The search; with re-ranking its `hits` are the re-ranked results, best first.
    pub result: SearchResult,
    /// The fitted view of each hit when re-ranked, aligned with `result.hits`.
    pub fitted_views: Vec<Option<View>>,
    /// For each hit, whether it matched the sketch with its sides swapped.
    pub mirrored: Vec<bool>,
    /// The re-ranked results with their fits, aligned with `result.hits`; empty when not
    /// re-ranked (what the refinement starts from).
    pub fitted: Vec<FittedHit>,
    /// The first [`REFINED_RESULT_COUNT`] results bent into the sketch, aligned with
    /// `result.hits` (`None` for a pose the database lacks); empty when "Follow drawing" is
    /// off or the results were not re-ranked. The hits past it are shown as captured.
    pub refinements: Vec<Option<Refinement>>,
    /// The pose the artist keeps selected ([`SearchRequest::pinned`]) when the search no longer
    /// ranks it: its camera fitted to this sketch anew, and bent into it with "Follow drawing".
    pub pinned: Option<PinnedAnswer>,
    /// How long the search took, with its refinement (not the histogram's count).
    pub elapsed: Duration,
    /// Whether `result.histogram` is counted yet.
    pub histogram_state: HistogramState,
}

/// Where an outcome's score histogram stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HistogramState {
    /// None is counted for this outcome (no search yet, or a search that counts none).
    Absent,
    /// The results are in and the worker counts the histogram next; until it arrives,
    /// `result.histogram` holds the counts of the results shown before (so that the plot does
    /// not blink), or none.
    Pending,
    /// Counted exactly, over every feature, for this sketch.
    Counted,
}

/// The pose the artist keeps selected while the drawing changes: the 3D view's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinned {
    /// The pose.
    pub pose: u32,
    /// Whether it matched the sketch with its sides swapped.
    pub mirrored: bool,
    /// Its last fitted view, where the new fit starts.
    pub start: View,
}

/// A pinned pose the search did not rank, fitted and refined against the new sketch.
#[derive(Clone, Debug, PartialEq)]
pub struct PinnedAnswer {
    /// The pose.
    pub pose: u32,
    /// Its camera, fitted to the sketch from its last view.
    pub view: View,
    /// Its refinement into the sketch, with "Follow drawing" on.
    pub refinement: Option<Refinement>,
}

impl SearchOutcome {
    /// No results (before the first search).
    pub fn empty() -> SearchOutcome {
        SearchOutcome {
            result: SearchResult {
                hits: Vec::new(),
                histogram: [0; HISTOGRAM_BINS],
                max_score: 0,
                features_scanned: 0,
            },
            fitted_views: Vec::new(),
            mirrored: Vec::new(),
            fitted: Vec::new(),
            refinements: Vec::new(),
            pinned: None,
            elapsed: Duration::ZERO,
            histogram_state: HistogramState::Absent,
        }
    }
}

/// Searches `db` for `sketch` with `settings`: the paper's bit ranking, re-ranked by a fit of
/// the camera when `settings.rerank` is on.
pub fn run_search(db: &Database, sketch: &Sketch, settings: &SearchSettings) -> SearchOutcome {
    let started = Instant::now();
    let query_options = QueryOptions {
        tolerance: settings.tolerance,
    };
    let k = settings.result_count;
    let (mut result, fitted) = if settings.rerank {
        let options = RerankOptions {
            k,
            // Diversity drops near-duplicates, so fit more candidates than results wanted.
            candidates: RerankOptions::default().candidates.max(2 * k),
            mirrored: settings.mirrored,
            ..RerankOptions::default()
        };
        // The histogram is counted after the results ([`count_histogram`]).
        search_and_rerank(db, sketch, &query_options, &options, false)
    } else {
        let options = SearchOptions {
            k,
            histogram: false,
            ..SearchOptions::default()
        };
        (
            db.search_sketch(sketch, &query_options, &options),
            Vec::new(),
        )
    };
    // A sketch too degenerate to fit a camera to keeps the bit ranking.
    let (fitted_views, mirrored) = if fitted.is_empty() {
        result.hits.truncate(k);
        (
            vec![None; result.hits.len()],
            vec![false; result.hits.len()],
        )
    } else {
        result.hits = fitted.iter().map(|f| f.hit).collect();
        (
            fitted.iter().map(|f| Some(f.fit.view)).collect(),
            fitted.iter().map(|f| f.mirrored).collect(),
        )
    };
    SearchOutcome {
        result,
        fitted_views,
        mirrored,
        fitted,
        refinements: Vec::new(),
        pinned: None,
        elapsed: started.elapsed(),
        histogram_state: HistogramState::Pending,
    }
}

/// Counts the score histogram of an outcome that waits for it ([`HistogramState::Pending`]):
/// every feature's score for the sketch, exactly, as the bit search would have counted it.
/// The count goes in parts and is given up as soon as `stop` says so between two of them (a
/// newer sketch waits: on a library of every frame the whole count takes some 4 ms); the
/// outcome then still waits. Any other outcome is left as it is.
pub fn count_histogram(
    db: &Database,
    sketch: &Sketch,
    settings: &SearchSettings,
    outcome: &mut SearchOutcome,
    stop: &dyn Fn() -> bool,
) {
    if outcome.histogram_state != HistogramState::Pending {
        return;
    }
    let query_options = QueryOptions {
        tolerance: settings.tolerance,
    };
    if let Some(histogram) = db.score_histogram_unless(sketch, &query_options, stop) {
        outcome.result.histogram = histogram;
        outcome.histogram_state = HistogramState::Counted;
    }
}

/// With "Follow drawing" on and the results re-ranked, bends the first
/// [`REFINED_RESULT_COUNT`] results of `outcome` into `sketch` ([`refine_hits`]) and adds
/// them to it; otherwise leaves it as it is. The refinement's time is added to the outcome's.
pub fn refine_outcome(
    db: &Database,
    sketch: &Sketch,
    settings: &SearchSettings,
    outcome: &mut SearchOutcome,
) {
    // Only the fitted view says where the pose is seen from: without it there is nothing to
    // bend toward. A fake search may give no fits, or fits not aligned with its hits.
    if !(settings.rerank && settings.follow_drawing)
        || outcome.fitted.len() != outcome.result.hits.len()
        || outcome.fitted.is_empty()
    {
        return;
    }
    let started = Instant::now();
    outcome.refinements = refine_hits(
        db,
        &outcome.fitted,
        sketch,
        &RefineOptions::default(),
        REFINED_RESULT_COUNT,
    );
    outcome.elapsed += started.elapsed();
}

/// With the results re-ranked, fits the camera of the `pinned` pose to `sketch` anew (from
/// its last view) when the search did not rank it, and bends it into the sketch with "Follow
/// drawing" on: the selected result follows the drawing whether or not it is still a result.
pub fn answer_pinned(
    db: &Database,
    sketch: &Sketch,
    settings: &SearchSettings,
    pinned: &Pinned,
    outcome: &mut SearchOutcome,
) {
    if !settings.rerank || outcome.result.hits.iter().any(|h| h.pose == pinned.pose) {
        return;
    }
    let Some(stored) = db.pose(pinned.pose) else {
        return;
    };
    let started = Instant::now();
    let as_matched = if pinned.mirrored {
        kamae_core::query::sides_swapped(sketch)
    } else {
        *sketch
    };
    let Some(fit) = fit_view(stored.joints, &as_matched, pinned.start) else {
        return;
    };
    let refinement = settings
        .follow_drawing
        .then(|| {
            refine_stored(
                db,
                pinned.pose,
                fit.view,
                pinned.mirrored,
                sketch,
                &RefineOptions::default(),
            )
        })
        .flatten();
    outcome.pinned = Some(PinnedAnswer {
        pose: pinned.pose,
        view: fit.view,
        refinement,
    });
    outcome.elapsed += started.elapsed();
}

/// The worker's answer to one request: `search`, then [`refine_outcome`] and
/// [`answer_pinned`]. A bug in any must cost one answer, not the worker (which would leave the
/// results frozen): the answer is then empty.
pub fn answer_request(
    search: &SearchFunction,
    db: &Database,
    sketch: &Sketch,
    settings: &SearchSettings,
    pinned: Option<&Pinned>,
) -> SearchOutcome {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut outcome = search(db, sketch, settings);
        refine_outcome(db, sketch, settings, &mut outcome);
        if let Some(pinned) = pinned {
            answer_pinned(db, sketch, settings, pinned, &mut outcome);
        }
        outcome
    }))
    .unwrap_or_else(|_| SearchOutcome::empty())
}

/// The search the worker runs: [`run_search`] in the product, a fake in tests.
pub type SearchFunction =
    Arc<dyn Fn(&Database, &Sketch, &SearchSettings) -> SearchOutcome + Send + Sync>;

/// The product's search function, [`run_search`].
pub fn default_search_function() -> SearchFunction {
    Arc::new(run_search)
}

/// Whether [`SearchState::refresh`] waits for the answer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SearchMode {
    /// The UI never waits: answers are taken when they arrive (the product).
    #[default]
    Background,
    /// [`SearchState::refresh`] waits for the answer to the newest request (tests, so that the
    /// results are there right after a frame).
    Blocking,
}

/// What the worker is asked to search.
#[derive(Clone)]
pub struct SearchRequest {
    /// The [`SearchState::revision`] this request was made for.
    pub revision: u64,
    /// The generation of `database` ([`crate::library::Library::generation`]).
    pub database_generation: u64,
    /// The database to search.
    pub database: Arc<Database>,
    /// The sketch.
    pub sketch: Sketch,
    /// The search settings.
    pub settings: SearchSettings,
    /// The pose the artist keeps selected, fitted and refined too when not ranked.
    pub pinned: Option<Pinned>,
    /// How long the worker waits for a newer request before it counts the histogram:
    /// [`HISTOGRAM_REST_WHILE_DRAGGING`] while a joint is dragged, otherwise zero.
    pub histogram_rest: Duration,
    /// The lane that should answer: [`Lane::Drag`] while a joint is dragged.
    pub lane: Lane,
}

/// The worker's answer to a [`SearchRequest`].
#[derive(Clone, Debug)]
pub struct SearchAnswer {
    /// The request's revision.
    pub revision: u64,
    /// The request's database generation.
    pub database_generation: u64,
    /// The results.
    pub outcome: SearchOutcome,
}

/// One lane's "latest request" slot.
#[derive(Default)]
struct LaneSlot {
    /// The newest request not started yet; a newer one replaces it.
    request: Option<SearchRequest>,
    /// The revision being searched, and since when.
    running: Option<(u64, Instant)>,
}

/// One lane's slot and the condition its thread waits on. The lanes share no lock: a drag
/// lane's thread, preempted while it holds its own, keeps no settled thread waiting, and the UI
/// only tries the drag lane's lock ([`crate::priority`]).
#[derive(Default)]
struct LaneShared {
    slot: Mutex<LaneSlot>,
    wake: Condvar,
}

struct Shared {
    lanes: [LaneShared; 2],
    /// The newest revision submitted, to either lane: a lane's thread gives up the histogram
    /// of an older one without taking the other lane's lock.
    newest: AtomicU64,
    quit: AtomicBool,
}

impl Shared {
    /// Whether a request newer than `revision` was submitted, or the worker is told to quit.
    fn superseded(&self, revision: u64) -> bool {
        self.newest.load(Ordering::SeqCst) > revision || self.quit.load(Ordering::SeqCst)
    }
}

/// Called by the worker when an answer is ready (the app: `egui::Context::request_repaint`).
pub type WakeUi = Arc<dyn Fn() + Send + Sync>;

/// How long the worker waits for a drag's next position before it counts the histogram of
/// the last one: longer than the gap between two pointer events of a moving pen or mouse, short
/// enough that the plot follows soon after the pen rests or lifts.
pub const HISTOGRAM_REST_WHILE_DRAGGING: Duration = Duration::from_millis(120);

/// The names of the drag lane's threads: its search thread and its thread pool's threads.
pub const DRAG_THREAD_NAMES: [&str; 2] = ["kamae-drag-srch", "kamae-drag-pool"];

/// The search worker: a long-lived thread per [`Lane`], answering the newest
/// [`SearchRequest`].
///
/// The settled lane's thread searches in the process's thread pool at the normal priority.
/// The drag lane's thread and its own thread pool run in the idle scheduling class
/// ([`crate::priority`]), so a drag's searches never keep a core from the UI thread. A newer
/// request replaces the waiting one in either lane; a search already running finishes, and its
/// answer is dropped by [`SearchState`] if a newer one was shown.
pub struct SearchWorker {
    shared: Arc<Shared>,
    answers: Receiver<SearchAnswer>,
    threads: [Option<std::thread::JoinHandle<()>>; 2],
}

impl SearchWorker {
    /// Starts the worker's threads; they run `search` and call `wake_ui` after each answer (the
    /// drag lane through a [`HandOver`]).
    pub fn spawn(search: SearchFunction, wake_ui: WakeUi) -> SearchWorker {
        let shared = Arc::new(Shared {
            lanes: Default::default(),
            newest: AtomicU64::new(0),
            quit: AtomicBool::new(false),
        });
        let (sender, answers) = channel();
        let threads = Lane::ALL.map(|lane| {
            let shared = Arc::clone(&shared);
            let search = Arc::clone(&search);
            let (name, relay_name) = match lane {
                Lane::Settled => ("kamae-search", ""),
                Lane::Drag => (DRAG_THREAD_NAMES[0], "kamae-drag-answer"),
            };
            let wake_ui = Arc::clone(&wake_ui);
            let hand_over = HandOver::new(lane, relay_name, sender.clone(), move || wake_ui());
            spawn_in_lane(name, lane, move || {
                worker_loop(&shared, lane, &search, &hand_over);
            })
        });
        SearchWorker {
            shared,
            answers,
            threads,
        }
    }

    /// Whether the settled lane's thread started (it may not, when the system is out of
    /// threads); without it the app searches on the UI thread.
    pub fn is_alive(&self) -> bool {
        self.lane_is_alive(Lane::Settled)
    }

    fn lane_is_alive(&self, lane: Lane) -> bool {
        self.threads[lane.index()]
            .as_ref()
            .is_some_and(|t| !t.is_finished())
    }

    /// Hands `request` to the worker, replacing any request it has not started yet, in either
    /// lane, and says which lane it went to. A drag's request goes to the settled lane instead when the drag lane has no
    /// thread, holds its lock just now, or has been on one search for longer than
    /// [`DRAG_LANE_PATIENCE`] (other programs keep the cores busy, and the idle class gets
    /// none). Never waits for the drag lane.
    pub fn submit(&self, request: SearchRequest) -> Lane {
        self.shared
            .newest
            .fetch_max(request.revision, Ordering::SeqCst);
        let [settled, drag] = &self.shared.lanes;
        let mut request = Some(request);
        if request.as_ref().is_some_and(|r| r.lane == Lane::Drag)
            && self.lane_is_alive(Lane::Drag)
            && let Some(mut slot) = Lane::Drag.lock_from_ui(&drag.slot)
            && slot
                .running
                .is_none_or(|(_, since)| since.elapsed() <= DRAG_LANE_PATIENCE)
        {
            slot.request = request.take();
            drop(slot);
            drag.wake.notify_all();
        } else if let Some(mut slot) = Lane::Drag.lock_from_ui(&drag.slot) {
            // Superseded; if the lock is held, the drag lane searches a stale sketch, whose
            // answer is dropped.
            slot.request = None;
        }
        let lane = if request.is_some() {
            Lane::Settled
        } else {
            Lane::Drag
        };
        if let Some(mut slot) = Lane::Settled.lock_from_ui(&settled.slot) {
            slot.request = request;
        }
        settled.wake.notify_all();
        // A lane resting before its histogram gives it up for the newer request.
        drag.wake.notify_all();
        lane
    }

    /// The next answer, if one is ready.
    pub fn try_answer(&self) -> Option<SearchAnswer> {
        self.answers.try_recv().ok()
    }

    /// The next answer, waiting up to `timeout` for it.
    pub fn wait_answer(&self, timeout: Duration) -> Option<SearchAnswer> {
        self.answers.recv_timeout(timeout).ok()
    }

    /// Whether a request is waiting or being searched, in either lane (a drag lane that holds
    /// its lock just now counts as busy).
    pub fn is_busy(&self) -> bool {
        self.shared.lanes.iter().any(|lane| {
            lane.slot
                .try_lock()
                .map(|slot| slot.request.is_some() || slot.running.is_some())
                .unwrap_or(true)
        })
    }
}

impl Drop for SearchWorker {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        for (lane, shared) in Lane::ALL.iter().zip(&self.shared.lanes) {
            // Under the lock, so that a thread about to wait sees the order to quit; the drag
            // lane's is only tried, and its thread sees the order within
            // [`QUIT_LOOK_INTERVAL`] if it missed the call.
            if let Some(mut slot) = lane.lock_from_ui(&shared.slot) {
                slot.request = None;
            }
            shared.wake.notify_all();
        }
        // The threads finish at most the search in progress; don't wait for them.
        for thread in &mut self.threads {
            drop(thread.take());
        }
    }
}

/// The drag lane's own thread pool, in the idle scheduling class like its search thread, made
/// on the lane's first request; `None` if it cannot be made (the search then runs on the
/// process's pool).
fn drag_lane_pool() -> Option<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(rayon::current_num_threads())
        .thread_name(|_| DRAG_THREAD_NAMES[1].to_owned())
        .start_handler(|_| {
            let _ = crate::priority::lower_current_thread(Lane::Drag);
        })
        .build()
        .ok()
}

/// One lane's thread: takes the newest request of its lane, answers it, wakes the UI; until
/// told to quit.
fn worker_loop(
    shared: &Shared,
    lane: Lane,
    search: &SearchFunction,
    to_ui: &HandOver<SearchAnswer>,
) {
    let own = &shared.lanes[lane.index()];
    let mut pool: Option<Option<rayon::ThreadPool>> = None;
    loop {
        let request = {
            let Ok(mut slot) = own.slot.lock() else {
                return;
            };
            slot.running = None;
            while slot.request.is_none() && !shared.quit.load(Ordering::SeqCst) {
                slot = match own.wake.wait_timeout(slot, QUIT_LOOK_INTERVAL) {
                    Ok((slot, _)) => slot,
                    Err(_) => return,
                };
            }
            let Some(request) = slot
                .request
                .take()
                .filter(|_| !shared.quit.load(Ordering::SeqCst))
            else {
                return;
            };
            slot.running = Some((request.revision, Instant::now()));
            request
        };
        let pool = match lane {
            Lane::Settled => None,
            Lane::Drag => pool.get_or_insert_with(drag_lane_pool).as_ref(),
        };
        let in_lane = |work: &mut (dyn FnMut() + Send)| match pool {
            Some(pool) => pool.install(&mut *work),
            None => work(),
        };
        let mut outcome = None;
        in_lane(&mut || {
            outcome = Some(answer_request(
                search,
                &request.database,
                &request.sketch,
                &request.settings,
                request.pinned.as_ref(),
            ));
        });
        // The lane is free from here (a rest or a count gives way to a newer request), so a
        // drag's next request may come to it again.
        if let Ok(mut slot) = own.slot.lock() {
            slot.running = None;
        }
        let answer = SearchAnswer {
            revision: request.revision,
            database_generation: request.database_generation,
            outcome: outcome.unwrap_or_else(SearchOutcome::empty),
        };
        let pending = answer.outcome.histogram_state == HistogramState::Pending;
        let follow_up = pending.then(|| answer.clone());
        if !to_ui.send(answer) {
            return;
        }
        // Then the histogram, unless a newer sketch came, or until one does: its answer comes
        // first.
        let newer_waiting = || shared.superseded(request.revision);
        if follow_up.is_some() && !request.histogram_rest.is_zero() {
            rest_unless_newer(shared, own, request.revision, request.histogram_rest);
        }
        if let Some(mut answer) = follow_up
            && !newer_waiting()
        {
            let mut counted = Err(());
            in_lane(&mut || {
                counted = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    count_histogram(
                        &request.database,
                        &request.sketch,
                        &request.settings,
                        &mut answer.outcome,
                        &newer_waiting,
                    );
                }))
                .map_err(|_| ());
            });
            if counted.is_err() || answer.outcome.histogram_state != HistogramState::Counted {
                continue;
            }
            if !to_ui.send(answer) {
                return;
            }
        }
    }
}

/// Waits until a request newer than `revision` arrives (in either lane, or the order to
/// quit), or `rest` has passed.
fn rest_unless_newer(shared: &Shared, own: &LaneShared, revision: u64, rest: Duration) {
    let deadline = Instant::now() + rest;
    let Ok(mut slot) = own.slot.lock() else {
        return;
    };
    while !shared.superseded(revision) {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return;
        }
        slot = match own.wake.wait_timeout(slot, left) {
            Ok((slot, _)) => slot,
            Err(_) => return,
        };
    }
}

/// What a search depends on: when none of it changed, the last results stand.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SearchKey {
    sketch_revision: u64,
    settings: SearchSettings,
    database_generation: u64,
}

/// What [`SearchState::refresh`] did.
#[must_use]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refresh {
    /// Nothing changed since the last request.
    Unchanged,
    /// A request went to the worker; `sketch_changed` when its sketch is not the one asked for
    /// before.
    Submitted {
        /// The sketch changed since the last request (not only the settings or the database).
        sketch_changed: bool,
        /// An answer was taken in and is shown from now on ([`SearchMode::Blocking`]).
        answered: bool,
    },
}

/// The search: the revision asked for, the worker asked, and the answer shown.
pub struct SearchState {
    mode: SearchMode,
    search: SearchFunction,
    /// Started on the first [`SearchState::refresh`], which brings the context to wake.
    worker: Option<SearchWorker>,
    key: Option<SearchKey>,
    revision: u64,
    /// The revision and sketch revision of the last request sent.
    submitted: Option<(u64, u64)>,
    shown: SearchOutcome,
    shown_revision: u64,
    /// Since when the results shown are older than the newest request.
    pending_since: Option<Instant>,
    count: u64,
    /// The pose the artist keeps selected ([`SearchState::pin`]).
    pinned: Option<Pinned>,
    /// Whether a joint is being dragged ([`SearchState::set_dragging`]).
    dragging: bool,
    /// The lane the last request went to.
    submitted_lane: Lane,
}

impl Default for SearchState {
    fn default() -> Self {
        SearchState::new(SearchMode::Background, default_search_function())
    }
}

impl std::fmt::Debug for SearchState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SearchState")
            .field("mode", &self.mode)
            .field("revision", &self.revision)
            .field("shown_revision", &self.shown_revision)
            .field("count", &self.count)
            .finish_non_exhaustive()
    }
}

impl SearchState {
    /// No search run yet; searches will run `search`, and [`SearchState::refresh`] waits for
    /// them in [`SearchMode::Blocking`].
    pub fn new(mode: SearchMode, search: SearchFunction) -> SearchState {
        SearchState {
            mode,
            search,
            worker: None,
            key: None,
            revision: 0,
            submitted: None,
            shown: SearchOutcome::empty(),
            shown_revision: 0,
            pending_since: None,
            count: 0,
            pinned: None,
            dragging: false,
            submitted_lane: Lane::Settled,
        }
    }

    /// Tells the search whether a joint is being dragged, so that its requests go to the drag
    /// lane ([`Lane::Drag`]) and let the worker wait for the drag's next position before
    /// counting the histogram ([`HISTOGRAM_REST_WHILE_DRAGGING`]). Takes effect with the next
    /// request. In
    /// [`SearchMode::Blocking`] nothing waits, since the caller waits for the count.
    ///
    /// When a drag ends before its last request was answered and that request went to the drag
    /// lane, it is asked again on the settled lane: the release changes nothing of the sketch,
    /// so no other request would come, and the drag lane may be starved by other programs. A
    /// request that went to the settled lane already (the drag lane was starved) is left to
    /// finish.
    pub fn set_dragging(&mut self, dragging: bool) {
        if self.drags_in_background()
            && !dragging
            && self.is_searching()
            && self.submitted_lane == Lane::Drag
        {
            self.revision += 1;
        }
        self.dragging = dragging;
    }

    /// Whether requests are a drag's: a joint is dragged and nothing waits for the answers.
    fn drags_in_background(&self) -> bool {
        self.dragging && self.mode == SearchMode::Background
    }

    /// Keeps `pinned` (the 3D view's pose) fitted and refined against every new sketch, even
    /// when the search stops ranking it; `None` when no result is open. Takes effect with the
    /// next request. A new pin of a pose that the results shown neither rank nor answer for
    /// (a frame of the scrubber taken into use) asks for one now: it has no fit yet. A pose
    /// chosen among the results needs none.
    pub fn pin(&mut self, pinned: Option<Pinned>) {
        let new_pose = pinned.map(|p| p.pose) != self.pinned.map(|p| p.pose);
        self.pinned = pinned;
        if let Some(p) = pinned
            && new_pose
            && self.position(p.pose).is_none()
            && self.pinned_answer(p.pose).is_none()
        {
            self.revision += 1;
        }
    }

    /// The answer for the pinned pose, when the results shown do not rank it.
    pub fn pinned_answer(&self, pose: u32) -> Option<&PinnedAnswer> {
        self.shown.pinned.as_ref().filter(|p| p.pose == pose)
    }

    /// Takes in the sketch, the settings and the database generation: bumps the revision if
    /// any changed, and lets go of the results shown if the database did (they are another
    /// database's poses). Sends nothing; [`SearchState::refresh`] does.
    pub fn sync(
        &mut self,
        model: &SketchModel,
        settings: &SearchSettings,
        database_generation: u64,
    ) {
        let key = SearchKey {
            sketch_revision: model.revision(),
            settings: *settings,
            database_generation,
        };
        if self.key == Some(key) {
            return;
        }
        if self
            .key
            .is_some_and(|last| last.database_generation != database_generation)
        {
            self.shown = SearchOutcome::empty();
        }
        self.key = Some(key);
        self.revision += 1;
    }

    /// Sends the worker a request if the sketch, the settings or the database changed since
    /// the last one; in [`SearchMode::Blocking`] waits for its answer. `ctx` is woken when an
    /// answer arrives.
    pub fn refresh(
        &mut self,
        ctx: &egui::Context,
        db: &Arc<Database>,
        model: &SketchModel,
        settings: &SearchSettings,
        database_generation: u64,
    ) -> Refresh {
        self.sync(model, settings, database_generation);
        if self
            .submitted
            .is_some_and(|(revision, _)| revision == self.revision)
        {
            return Refresh::Unchanged;
        }
        let sketch_changed = self
            .submitted
            .is_some_and(|(_, sketch_revision)| sketch_revision != model.revision());
        self.submitted = Some((self.revision, model.revision()));
        self.pending_since.get_or_insert_with(Instant::now);
        let request = SearchRequest {
            revision: self.revision,
            database_generation,
            database: Arc::clone(db),
            sketch: *model.joints(),
            settings: *settings,
            pinned: self.pinned,
            histogram_rest: if self.drags_in_background() {
                HISTOGRAM_REST_WHILE_DRAGGING
            } else {
                Duration::ZERO
            },
            lane: if self.drags_in_background() {
                Lane::Drag
            } else {
                Lane::Settled
            },
        };
        let search = &self.search;
        let worker = self.worker.get_or_insert_with(|| {
            let ctx = ctx.clone();
            SearchWorker::spawn(Arc::clone(search), Arc::new(move || ctx.request_repaint()))
        });
        if !worker.is_alive() {
            // No thread to answer: search here rather than never.
            let mut outcome = answer_request(
                &self.search,
                db,
                model.joints(),
                settings,
                self.pinned.as_ref(),
            );
            count_histogram(db, model.joints(), settings, &mut outcome, &|| false);
            self.submitted_lane = Lane::Settled;
            let answered = self.accept(SearchAnswer {
                revision: request.revision,
                database_generation,
                outcome,
            });
            return Refresh::Submitted {
                sketch_changed,
                answered,
            };
        }
        self.submitted_lane = worker.submit(request);
        let answered = match self.mode {
            SearchMode::Background => false,
            SearchMode::Blocking => self.wait_for_current(BLOCKING_TIMEOUT),
        };
        Refresh::Submitted {
            sketch_changed,
            answered,
        }
    }

    /// Takes in the answers that arrived; true if one of them is shown from now on.
    pub fn poll(&mut self) -> bool {
        let mut shown = false;
        while let Some(answer) = self.worker.as_ref().and_then(SearchWorker::try_answer) {
            shown |= self.accept(answer);
        }
        shown
    }

    /// Waits up to `timeout` until the answer for the newest request is shown; true if it is.
    /// For tests and scripts: the product never waits.
    pub fn wait_for_current(&mut self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        // The histogram too: it follows the results.
        while self.is_searching() || self.shown.histogram_state == HistogramState::Pending {
            let left = deadline.saturating_duration_since(Instant::now());
            let Some(answer) = self.worker.as_ref().and_then(|w| w.wait_answer(left)) else {
                return false;
            };
            self.accept(answer);
        }
        true
    }

    /// Waits up to `timeout` for the worker's next answer and takes it in; true if one came
    /// (whether or not it is shown). For tests.
    pub fn wait_next_answer(&mut self, timeout: Duration) -> bool {
        match self.worker.as_ref().and_then(|w| w.wait_answer(timeout)) {
            Some(answer) => {
                self.accept(answer);
                true
            }
            None => false,
        }
    }

    /// Shows `answer` unless it is older than the results shown or was computed on another
    /// database than the one in use; true if it is shown.
    fn accept(&mut self, mut answer: SearchAnswer) -> bool {
        let current_generation = self.key.map(|k| k.database_generation);
        if Some(answer.database_generation) != current_generation {
            return false;
        }
        // The histogram of the results shown: the same answer, counted.
        if answer.revision == self.shown_revision
            && self.shown.histogram_state == HistogramState::Pending
            && answer.outcome.histogram_state == HistogramState::Counted
        {
            self.shown.result.histogram = answer.outcome.result.histogram;
            self.shown.histogram_state = HistogramState::Counted;
            return true;
        }
        if answer.revision <= self.shown_revision {
            return false;
        }
        if answer.outcome.histogram_state == HistogramState::Pending {
            // Until it is counted, the plot keeps the counts it has.
            answer.outcome.result.histogram = self.shown.result.histogram;
        }
        self.shown = answer.outcome;
        self.shown_revision = answer.revision;
        self.count += 1;
        if self.shown_revision == self.revision {
            self.pending_since = None;
        }
        true
    }

    /// The revision of the search's inputs: bumped by every change of the sketch, the search
    /// settings or the database.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// The revision the results shown were computed for (0 before the first answer).
    pub fn results_revision(&self) -> u64 {
        self.shown_revision
    }

    /// Whether the results shown are older than the newest request.
    pub fn is_searching(&self) -> bool {
        self.pending_since.is_some()
    }

    /// How long the results shown have been older than the newest request, if they are.
    pub fn searching_for(&self) -> Option<Duration> {
        self.pending_since.map(|since| since.elapsed())
    }

    /// The results shown.
    pub fn result(&self) -> &SearchResult {
        &self.shown.result
    }

    /// The fitted view of each result when re-ranked (aligned with the result's hits).
    pub fn fitted_views(&self) -> &[Option<View>] {
        &self.shown.fitted_views
    }

    /// How long the search shown took.
    pub fn elapsed(&self) -> Duration {
        self.shown.elapsed
    }

    /// Whether the histogram of the results shown is counted yet.
    pub fn histogram_state(&self) -> HistogramState {
        self.shown.histogram_state
    }

    /// Answers shown since the start.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Where result `pose` stands among the results shown.
    pub fn position(&self, pose: u32) -> Option<usize> {
        self.shown.result.hits.iter().position(|h| h.pose == pose)
    }

    /// The fitted view of result `pose`, when re-ranked.
    pub fn fitted_view(&self, pose: u32) -> Option<View> {
        let at = self.position(pose)?;
        self.shown.fitted_views.get(at).copied().flatten()
    }

    /// Each result's refinement, aligned with the result's hits: the first
    /// [`REFINED_RESULT_COUNT`] with "Follow drawing" on and the results re-ranked; empty
    /// otherwise.
    pub fn refinements(&self) -> &[Option<Refinement>] {
        &self.shown.refinements
    }

    /// The refinement of result `pose`, when it is among the refined results.
    pub fn refinement(&self, pose: u32) -> Option<&Refinement> {
        let at = self.position(pose)?;
        self.shown.refinements.get(at)?.as_ref()
    }

    /// Whether result `pose` matched the sketch with its sides swapped.
    pub fn is_mirrored(&self, pose: u32) -> bool {
        self.position(pose)
            .and_then(|at| self.shown.mirrored.get(at).copied())
            .unwrap_or(false)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use glam::Vec2;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::mpsc::Sender;

    const WAIT: Duration = Duration::from_secs(20);

    fn db(poses: usize) -> Arc<Database> {
        Arc::new(kamae_core::synthetic::random_database(poses, 2))
    }

    /// A fake search that says which database and sketch it ran on: `features_scanned` is the
    /// database's pose count and `max_score` the joints placed.
    fn marked(db: &Database, sketch: &Sketch) -> SearchOutcome {
        let mut outcome = SearchOutcome::empty();
        outcome.result.features_scanned = db.pose_count();
        outcome.result.max_score = sketch.iter().flatten().count() as u32;
        outcome
    }

    /// A fake search that reports each start on `started` and then waits for a permit on
    /// `permits`, so a test decides when each search ends; `calls` counts the searches.
    fn gated() -> (SearchFunction, Receiver<()>, Sender<()>, Arc<AtomicUsize>) {
        let (started_tx, started) = channel();
        let (permits, permit_rx) = channel::<()>();
        let started_tx = Mutex::new(started_tx);
        let permit_rx = Mutex::new(permit_rx);
        let calls = Arc::new(AtomicUsize::new(0));
        let counted = Arc::clone(&calls);
        let search: SearchFunction = Arc::new(move |db, sketch, _settings| {
            counted.fetch_add(1, Ordering::SeqCst);
            let _ = started_tx.lock().unwrap().send(());
            let _ = permit_rx.lock().unwrap().recv_timeout(WAIT);
            marked(db, sketch)
        });
        (search, started, permits, calls)
    }

    #[test]
    fn a_search_runs_once_per_change() {
        let ctx = egui::Context::default();
        let db = db(40);
        let mut model = SketchModel::new();
        let settings = SearchSettings::default();
        let mut search = SearchState::new(SearchMode::Blocking, default_search_function());
        assert!(search.result().hits.is_empty());
        let searched = |sketch_changed| Refresh::Submitted {
            sketch_changed,
            answered: true,
        };
        assert_eq!(
            search.refresh(&ctx, &db, &model, &settings, 0),
            searched(false)
        );
        assert_eq!(
            search.refresh(&ctx, &db, &model, &settings, 0),
            Refresh::Unchanged
        );
        model.place_next(Vec2::new(0.0, -100.0));
        model.place_next(Vec2::new(0.0, 40.0));
        assert_eq!(
            search.refresh(&ctx, &db, &model, &settings, 0),
            searched(true)
        );
        assert!(!search.result().hits.is_empty());
        assert_eq!(search.fitted_views().len(), search.result().hits.len());
        assert_eq!(
            search.refresh(&ctx, &db, &model, &settings, 1),
            searched(false)
        );
        assert_eq!(search.count(), 3);
        assert_eq!(search.revision(), 3);
        assert_eq!(search.results_revision(), 3);
        assert!(!search.is_searching());
    }

    #[test]
    fn follow_drawing_refines_the_first_results_in_the_answer() {
        let db = db(200);
        // Another pose's joints, bent: the sketch no stored pose matches exactly.
        let mut sketch = kamae_core::synthetic::traced_sketch(&db, 17, &View::new(30.0, 10.0), 10);
        if let Some(wrist) = sketch[kamae_core::Joint::LeftWrist.index()].as_mut() {
            *wrist += Vec2::new(0.15, -0.1);
        }
        let search = default_search_function();
        let on = SearchSettings::default();
        assert!(on.follow_drawing, "on by default");
        let outcome = answer_request(&search, &db, &sketch, &on, None);
        let refined = outcome.refinements.len();
        assert_eq!(refined, REFINED_RESULT_COUNT.min(outcome.result.hits.len()));
        assert!(refined > 0);
        assert!(
            outcome
                .refinements
                .iter()
                .flatten()
                .any(|r| r.not_refined.is_none() && r.pose.max_change_deg > 0.0)
        );
        let off = SearchSettings {
            follow_drawing: false,
            ..on
        };
        let plain = answer_request(&search, &db, &sketch, &off, None);
        assert!(plain.refinements.is_empty());
        assert_eq!(
            plain.result.hits.iter().map(|h| h.pose).collect::<Vec<_>>(),
            outcome
                .result
                .hits
                .iter()
                .map(|h| h.pose)
                .collect::<Vec<_>>(),
            "the refinement never changes the ranking"
        );
        let unranked = SearchSettings {
            rerank: false,
            ..on
        };
        assert!(
            answer_request(&search, &db, &sketch, &unranked, None)
                .refinements
                .is_empty()
        );
    }

    #[test]
    fn a_pinned_pose_the_search_no_longer_ranks_is_fitted_and_refined_anew() {
        let db = db(200);
        let mut sketch = kamae_core::synthetic::traced_sketch(&db, 17, &View::new(30.0, 10.0), 10);
        if let Some(wrist) = sketch[kamae_core::Joint::LeftWrist.index()].as_mut() {
            *wrist += Vec2::new(0.15, -0.1);
        }
        let search = default_search_function();
        let settings = SearchSettings {
            result_count: 3,
            ..SearchSettings::default()
        };
        let ranked = answer_request(&search, &db, &sketch, &settings, None);
        let shown: Vec<u32> = ranked.result.hits.iter().map(|h| h.pose).collect();
        let Some(outside) = (0..200u32).find(|p| !shown.contains(p)) else {
            panic!("every pose ranked: {shown:?}");
        };
        let start = View::new(-40.0, 5.0);
        let pinned = Pinned {
            pose: outside,
            mirrored: false,
            start,
        };
        let outcome = answer_request(&search, &db, &sketch, &settings, Some(&pinned));
        assert_eq!(
            outcome.result.hits, ranked.result.hits,
            "the pin changes no result"
        );
        let answer = outcome.pinned.expect("an answer for the unranked pose");
        assert_eq!(answer.pose, outside);
        // Its camera is fitted to this sketch: as good a fit as the fit from its start gives.
        let joints = db.pose(outside).map(|p| *p.joints).expect("pose");
        let fit = kamae_core::fit::fit_view(&joints, &sketch, start).expect("fit");
        assert_eq!(answer.view, fit.view);
        let refinement = answer.refinement.expect("refined with Follow drawing on");
        assert_eq!(refinement.not_refined, None);
        assert!(refinement.pose.fit_error <= fit.error + 1e-4);
        // Without Follow drawing: fitted, shown as captured.
        let off = SearchSettings {
            follow_drawing: false,
            ..settings
        };
        let outcome = answer_request(&search, &db, &sketch, &off, Some(&pinned));
        let answer = outcome.pinned.expect("still fitted");
        assert_eq!((answer.view, answer.refinement), (fit.view, None));
        // A pinned pose that is a result needs nothing of its own.
        let ranked_pin = Pinned {
            pose: shown[0],
            ..pinned
        };
        let outcome = answer_request(&search, &db, &sketch, &settings, Some(&ranked_pin));
        assert!(outcome.pinned.is_none());
    }

    #[test]
    fn an_older_answer_never_replaces_a_newer_one() {
        let mut search = SearchState::new(SearchMode::Background, default_search_function());
        let mut model = SketchModel::new();
        let settings = SearchSettings::default();
        for x in [0.0, 10.0, 20.0] {
            model.place_next(Vec2::new(x, 0.0));
            search.sync(&model, &settings, 0);
        }
        assert_eq!(search.revision(), 3);
        let answer = |revision: u64, joints: u32| {
            let mut outcome = SearchOutcome::empty();
            outcome.result.max_score = joints;
            SearchAnswer {
                revision,
                database_generation: 0,
                outcome,
            }
        };
        // Revision 2 arrives first, then 3, then 1 (the slowest) last.
        assert!(search.accept(answer(2, 2)));
        assert!(search.accept(answer(3, 3)));
        assert!(!search.accept(answer(1, 1)));
        assert!(!search.accept(answer(2, 2)));
        assert_eq!(search.results_revision(), 3);
        assert_eq!(search.result().max_score, 3);
        assert_eq!(search.count(), 2);
    }

    #[test]
    fn the_histogram_follows_the_results_counted_over_every_feature() {
        let ctx = egui::Context::default();
        let db = db(300);
        let mut model = SketchModel::new();
        for (x, y) in [(0.0, -100.0), (0.0, 40.0), (-40.0, -60.0), (40.0, -60.0)] {
            model.place_next(Vec2::new(x, y));
        }
        let settings = SearchSettings::default();
        // The search alone answers with the histogram pending; the count is exact.
        let mut outcome = run_search(&db, model.joints(), &settings);
        assert_eq!(outcome.histogram_state, HistogramState::Pending);
        assert_eq!(outcome.result.histogram, [0; HISTOGRAM_BINS]);
        // Given up when asked to: the outcome still waits.
        let mut stopped = outcome.clone();
        count_histogram(&db, model.joints(), &settings, &mut stopped, &|| true);
        assert_eq!(stopped.histogram_state, HistogramState::Pending);
        assert_eq!(stopped.result.histogram, [0; HISTOGRAM_BINS]);
        count_histogram(&db, model.joints(), &settings, &mut outcome, &|| false);
        assert_eq!(outcome.histogram_state, HistogramState::Counted);
        let total: u32 = outcome.result.histogram.iter().sum();
        assert_eq!(total as usize, db.feature_count());
        // The worker sends the results, then the same answer with the histogram.
        let mut search = SearchState::new(SearchMode::Background, default_search_function());
        assert!(matches!(
            search.refresh(&ctx, &db, &model, &settings, 0),
            Refresh::Submitted { .. }
        ));
        assert!(search.wait_next_answer(WAIT));
        assert_eq!(search.histogram_state(), HistogramState::Pending);
        assert!(!search.is_searching(), "the results are shown");
        let hits = search.result().hits.clone();
        assert!(search.wait_next_answer(WAIT));
        assert_eq!(search.histogram_state(), HistogramState::Counted);
        assert_eq!(search.result().histogram, outcome.result.histogram);
        assert_eq!(search.result().hits, hits, "the results stay");
        assert_eq!(search.count(), 1, "one answer, completed");
        // A new sketch's answer keeps the last counts until its own arrive.
        model.place_next(Vec2::new(-60.0, 0.0));
        let _ = search.refresh(&ctx, &db, &model, &settings, 0);
        assert!(search.wait_next_answer(WAIT));
        assert_eq!(search.histogram_state(), HistogramState::Pending);
        assert_eq!(search.result().histogram, outcome.result.histogram);
        // Blocking waits for the count too.
        let mut blocking = SearchState::new(SearchMode::Blocking, default_search_function());
        let refresh = blocking.refresh(&ctx, &db, &model, &settings, 0);
        assert!(matches!(refresh, Refresh::Submitted { answered: true, .. }));
        assert_eq!(blocking.histogram_state(), HistogramState::Counted);
        let total: u32 = blocking.result().histogram.iter().sum();
        assert_eq!(total as usize, db.feature_count());
    }

    #[test]
    fn while_a_joint_is_dragged_the_histogram_waits_for_the_next_position() {
        let db = db(300);
        let mut model = SketchModel::new();
        for (x, y) in [(0.0, -100.0), (0.0, 40.0), (-40.0, -60.0), (40.0, -60.0)] {
            model.place_next(Vec2::new(x, y));
        }
        // Long enough that a test thread slowed by a loaded machine still submits the next
        // step within it.
        let rest = Duration::from_secs(1);
        let request = |revision: u64, sketch: Sketch| SearchRequest {
            revision,
            database_generation: 0,
            database: Arc::clone(&db),
            sketch,
            settings: SearchSettings::default(),
            pinned: None,
            histogram_rest: rest,
            lane: Lane::Drag,
        };
        let worker = SearchWorker::spawn(default_search_function(), Arc::new(|| {}));
        worker.submit(request(1, *model.joints()));
        let first = worker
            .wait_answer(WAIT)
            .expect("the results of the first step");
        assert_eq!(first.revision, 1);
        assert_eq!(first.outcome.histogram_state, HistogramState::Pending);
        // The next step comes within the rest: the first step's count is never started.
        model.place_next(Vec2::new(-60.0, 0.0));
        // The rest starts after the worker has sent the second answer, so after this
        // submission, however late this thread sees the answer.
        let submitted = Instant::now();
        worker.submit(request(2, *model.joints()));
        let second = worker
            .wait_answer(WAIT)
            .expect("the results of the second step");
        assert_eq!(
            second.revision, 2,
            "no count of the first step came between"
        );
        assert_eq!(second.outcome.histogram_state, HistogramState::Pending);
        // No step follows (the pen rests or lifts): the count comes after the rest, exact.
        let counted = worker
            .wait_answer(WAIT)
            .expect("the second step's histogram");
        assert!(
            submitted.elapsed() >= rest,
            "counted before the rest was over"
        );
        assert_eq!(counted.revision, 2);
        assert_eq!(counted.outcome.histogram_state, HistogramState::Counted);
        let total: u32 = counted.outcome.result.histogram.iter().sum();
        assert_eq!(total as usize, db.feature_count());
        // The state asks for the rest only in the background and only while dragging.
        let ctx = egui::Context::default();
        let settings = SearchSettings::default();
        let mut search = SearchState::new(SearchMode::Background, default_search_function());
        search.set_dragging(true);
        let started = Instant::now();
        let _ = search.refresh(&ctx, &db, &model, &settings, 0);
        assert!(search.wait_next_answer(WAIT));
        assert_eq!(search.histogram_state(), HistogramState::Pending);
        assert!(search.wait_next_answer(WAIT));
        assert_eq!(search.histogram_state(), HistogramState::Counted);
        assert!(started.elapsed() >= HISTOGRAM_REST_WHILE_DRAGGING);
        let mut blocking = SearchState::new(SearchMode::Blocking, default_search_function());
        blocking.set_dragging(true);
        let refresh = blocking.refresh(&ctx, &db, &model, &settings, 0);
        assert!(matches!(refresh, Refresh::Submitted { answered: true, .. }));
        assert_eq!(blocking.histogram_state(), HistogramState::Counted);
    }

    #[test]
    fn the_newest_request_wins_when_several_queue_up() {
        let ctx = egui::Context::default();
        let (fake, started, permits, calls) = gated();
        let mut search = SearchState::new(SearchMode::Background, fake);
        let db = db(30);
        let settings = SearchSettings::default();
        let mut model = SketchModel::new();
        let _ = search.refresh(&ctx, &db, &model, &settings, 0);
        started.recv_timeout(WAIT).expect("the first search starts");
        // While the first search runs, three more sketches come; only the last is searched.
        for x in [0.0, 10.0, 20.0] {
            model.place_next(Vec2::new(x, 0.0));
            let _ = search.refresh(&ctx, &db, &model, &settings, 0);
        }
        assert_eq!(search.revision(), 4);
        for _ in 0..2 {
            permits.send(()).unwrap();
        }
        assert!(search.wait_for_current(WAIT));
        assert_eq!(
            calls.load(Ordering::SeqCst),
            2,
            "revisions 2 and 3 never ran"
        );
        assert_eq!(search.results_revision(), 4);
        assert_eq!(search.result().max_score, 3);
        assert!(!search.is_searching());
    }

    #[test]
    fn a_database_switch_drops_answers_for_the_old_database() {
        let ctx = egui::Context::default();
        let (fake, started, permits, _calls) = gated();
        let mut search = SearchState::new(SearchMode::Background, fake);
        let (old_db, new_db) = (db(30), db(45));
        let settings = SearchSettings::default();
        let mut model = SketchModel::new();
        model.place_next(Vec2::new(0.0, 0.0));
        // An answer on the old database is shown...
        let _ = search.refresh(&ctx, &old_db, &model, &settings, 0);
        started.recv_timeout(WAIT).unwrap();
        permits.send(()).unwrap();
        assert!(search.wait_for_current(WAIT));
        assert_eq!(search.result().features_scanned, 30);
        // ...then a search on it starts, and the database is switched while it runs.
        model.place_next(Vec2::new(0.0, 50.0));
        let _ = search.refresh(&ctx, &old_db, &model, &settings, 0);
        started.recv_timeout(WAIT).unwrap();
        let _ = search.refresh(&ctx, &new_db, &model, &settings, 1);
        assert_eq!(search.result().features_scanned, 0, "old results let go");
        permits.send(()).unwrap();
        assert!(search.wait_next_answer(WAIT));
        assert_eq!(
            search.result().features_scanned,
            0,
            "the old database's answer is never shown"
        );
        started.recv_timeout(WAIT).unwrap();
        permits.send(()).unwrap();
        assert!(search.wait_for_current(WAIT));
        assert_eq!(search.result().features_scanned, 45);
        assert_eq!(search.result().max_score, 2);
    }

    #[test]
    fn the_worker_survives_a_panicking_search_and_wakes_the_ui() {
        let woken = Arc::new(AtomicUsize::new(0));
        let count = Arc::clone(&woken);
        let worker = SearchWorker::spawn(
            Arc::new(|_, sketch, _| {
                assert!(sketch.iter().flatten().count() > 0, "deliberate failure");
                SearchOutcome::empty()
            }),
            Arc::new(move || {
                count.fetch_add(1, Ordering::SeqCst);
            }),
        );
        let request = |revision| SearchRequest {
            revision,
            database_generation: 0,
            database: db(10),
            sketch: [None; kamae_core::JOINT_COUNT],
            settings: SearchSettings::default(),
            pinned: None,
            histogram_rest: Duration::ZERO,
            lane: Lane::Settled,
        };
        for revision in 1..=2 {
            worker.submit(request(revision));
            let answer = worker
                .wait_answer(WAIT)
                .expect("an answer despite the panic");
            assert_eq!(answer.revision, revision);
        }
        // The UI is woken just after the answer is sent.
        let deadline = Instant::now() + WAIT;
        while woken.load(Ordering::SeqCst) < 2 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
        assert_eq!(woken.load(Ordering::SeqCst), 2);
    }

    #[test]
    fn a_drag_is_searched_in_the_idle_class_and_other_requests_beside_it_at_once() {
        // A fake search that says where it ran, and holds every search on a drag lane's thread
        // until the test lets it go.
        let (started_tx, started) = channel::<(String, bool)>();
        let (permits, permit_rx) = channel::<()>();
        let started_tx = Mutex::new(started_tx);
        let permit_rx = Mutex::new(permit_rx);
        let fake: SearchFunction = Arc::new(move |db, sketch, _settings| {
            let thread = std::thread::current().name().unwrap_or("").to_owned();
            let on_drag_lane = DRAG_THREAD_NAMES.contains(&thread.as_str());
            let idle = crate::priority::current_thread_is_idle();
            let _ = started_tx.lock().unwrap().send((thread, idle));
            if on_drag_lane {
                let _ = permit_rx.lock().unwrap().recv_timeout(WAIT);
            }
            marked(db, sketch)
        });
        let worker = SearchWorker::spawn(Arc::clone(&fake), Arc::new(|| {}));
        let database = db(20);
        let request = |revision: u64, lane: Lane| SearchRequest {
            revision,
            database_generation: 0,
            database: Arc::clone(&database),
            sketch: [None; kamae_core::JOINT_COUNT],
            settings: SearchSettings::default(),
            pinned: None,
            histogram_rest: Duration::ZERO,
            lane,
        };
        let linux = cfg!(target_os = "linux");
        // A drag's request runs in the drag lane's own pool, in the idle class.
        worker.submit(request(1, Lane::Drag));
        let (thread, idle) = started
            .recv_timeout(WAIT)
            .expect("the drag's search starts");
        assert_eq!(thread, DRAG_THREAD_NAMES[1]);
        assert_eq!(idle, linux);
        // A release while it runs is searched at once on the settled lane, at the normal
        // priority, and answered before the drag's search ends.
        worker.submit(request(2, Lane::Settled));
        let (thread, idle) = started
            .recv_timeout(WAIT)
            .expect("the release's search starts");
        assert_eq!((thread.as_str(), idle), ("kamae-search", false));
        let answer = worker.wait_answer(WAIT).expect("the release's answer");
        assert_eq!(answer.revision, 2);
        // The drag lane has been on one search for longer than its patience (as when other
        // programs keep the cores busy): the drag's next request goes to the settled lane.
        std::thread::sleep(DRAG_LANE_PATIENCE + Duration::from_millis(20));
        worker.submit(request(3, Lane::Drag));
        let (thread, _) = started
            .recv_timeout(WAIT)
            .expect("the next drag search starts");
        assert_eq!(thread, "kamae-search");
        assert_eq!(worker.wait_answer(WAIT).map(|a| a.revision), Some(3));
        // The held search ends with its own, older, answer; the lane takes drags again.
        permits.send(()).unwrap();
        assert_eq!(worker.wait_answer(WAIT).map(|a| a.revision), Some(1));
        worker.submit(request(4, Lane::Drag));
        let (thread, _) = started
            .recv_timeout(WAIT)
            .expect("the drag lane searches again");
        assert_eq!(thread, DRAG_THREAD_NAMES[1]);
        permits.send(()).unwrap();
        assert_eq!(worker.wait_answer(WAIT).map(|a| a.revision), Some(4));
        // The state asks for the drag lane only in the background and only while dragging.
        let ctx = egui::Context::default();
        let settings = SearchSettings::default();
        let mut model = SketchModel::new();
        let mut search = SearchState::new(SearchMode::Background, fake);
        search.set_dragging(true);
        model.place_next(Vec2::new(0.0, 0.0));
        let _ = search.refresh(&ctx, &database, &model, &settings, 0);
        let (thread, _) = started.recv_timeout(WAIT).expect("the state's drag search");
        assert_eq!(thread, DRAG_THREAD_NAMES[1]);
        permits.send(()).unwrap();
        assert!(search.wait_for_current(WAIT));
        search.set_dragging(false);
        model.place_next(Vec2::new(0.0, 50.0));
        let _ = search.refresh(&ctx, &database, &model, &settings, 0);
        let (thread, _) = started
            .recv_timeout(WAIT)
            .expect("the state's settled search");
        assert_eq!(thread, "kamae-search");
        assert!(search.wait_for_current(WAIT));
        assert_eq!(search.result().max_score, 2);
        // A drag that ends while its last search is held in the drag lane: the release asks
        // for the same sketch again on the settled lane, which answers it.
        search.set_dragging(true);
        model.place_next(Vec2::new(0.0, 90.0));
        let _ = search.refresh(&ctx, &database, &model, &settings, 0);
        let (thread, _) = started.recv_timeout(WAIT).expect("the drag's last search");
        assert_eq!(thread, DRAG_THREAD_NAMES[1]);
        let held = search.revision();
        search.set_dragging(false);
        let refresh = search.refresh(&ctx, &database, &model, &settings, 0);
        assert!(matches!(
            refresh,
            Refresh::Submitted {
                sketch_changed: false,
                ..
            }
        ));
        let (thread, _) = started.recv_timeout(WAIT).expect("the release's search");
        assert_eq!(thread, "kamae-search");
        assert!(search.wait_next_answer(WAIT));
        assert_eq!(search.results_revision(), held + 1);
        assert_eq!(search.result().max_score, 3);
        assert!(!search.is_searching());
        // The held search ends; its older answer is dropped.
        permits.send(()).unwrap();
        assert!(search.wait_next_answer(WAIT));
        assert_eq!(search.results_revision(), held + 1);
        // A drag whose last answer came in time asks for nothing more at its release.
        search.set_dragging(true);
        search.set_dragging(false);
        assert_eq!(
            search.refresh(&ctx, &database, &model, &settings, 0),
            Refresh::Unchanged
        );
        // A drag whose last request went to the settled lane, past the held drag lane's
        // patience: the release leaves that search to finish rather than ask again.
        search.set_dragging(true);
        model.place_next(Vec2::new(0.0, 130.0));
        let _ = search.refresh(&ctx, &database, &model, &settings, 0);
        let (thread, _) = started.recv_timeout(WAIT).expect("a held drag search");
        assert_eq!(thread, DRAG_THREAD_NAMES[1]);
        std::thread::sleep(DRAG_LANE_PATIENCE + Duration::from_millis(20));
        model.place_next(Vec2::new(0.0, 170.0));
        let _ = search.refresh(&ctx, &database, &model, &settings, 0);
        let (thread, _) = started
            .recv_timeout(WAIT)
            .expect("the drag's settled search");
        assert_eq!(thread, "kamae-search");
        let last = search.revision();
        // Not taken in yet, so the results shown are older than the request.
        assert!(search.is_searching());
        search.set_dragging(false);
        assert_eq!(
            search.refresh(&ctx, &database, &model, &settings, 0),
            Refresh::Unchanged
        );
        assert!(search.wait_for_current(WAIT));
        assert_eq!(search.results_revision(), last);
        permits.send(()).unwrap();
    }
}
