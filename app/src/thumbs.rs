//! Result thumbnails: rendered by the core's tiny-skia renderer on a worker thread, uploaded as
//! textures on the UI thread, and cached by (pose, view, refined channels, size), so a frame
//! never waits for one. A refined result ("Follow drawing") is rendered from its refined
//! channels, keyed by a fingerprint of them, so a new refinement is a new thumbnail and the
//! same one again is a cache hit.
//!
//! Every frame the UI asks for the thumbnails it shows ([`Thumbnails::get`]); whatever is
//! missing becomes the worker's to-do list, replacing the previous one, so results that
//! scrolled away or were replaced by a new search are never rendered.
//!
//! While a joint is dragged every pointer position refits every result's camera and bends the
//! first ten anew, so every thumbnail's key changes at every step. Rendering them all again
//! kept a core busy with images that were replaced before they were seen, and left the cards
//! blank in between. So a card whose exact thumbnail is missing shows the last thumbnail
//! rendered of the same pose (a *stand-in*), and during a gesture ([`Pace::Gesture`]) a card
//! whose stand-in is younger than [`GESTURE_REFRESH`] asks for nothing, and nothing is
//! prefetched. When the gesture ends every card asks for its exact thumbnail again.
//!
//! The worker has a thread for each [`Lane`] ([`crate::priority`]): during a gesture the
//! to-do list is the drag lane's, whose thread runs in the idle scheduling class so that a
//! drag's thumbnails never keep a core from the frame; otherwise the settled lane's thread, at
//! the normal priority, renders it. If the idle class gets no core (other programs keep every
//! core busy), the cards keep their stand-ins until the gesture ends.

use crate::priority::{HandOver, Lane, QUIT_LOOK_INTERVAL, spawn_in_lane};
use egui::{ColorImage, TextureHandle, TextureOptions};
use kamae_core::Database;
use kamae_core::render::{Figure, RenderStyle, render_figure};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Most textures kept; the least recently shown are dropped first.
pub const MAX_CACHED_TEXTURES: usize = 400;

/// During a gesture, how old a card's stand-in may grow before the card asks for its exact
/// thumbnail: the thumbnails follow a drag some six times a second.
pub const GESTURE_REFRESH: Duration = Duration::from_millis(150);

/// How eagerly thumbnails are rendered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pace {
    /// Every card asks for its exact thumbnail, and the rest of the results are prefetched.
    Settled,
    /// A joint is being moved: cards make do with their stand-ins, refreshed every
    /// [`GESTURE_REFRESH`], and nothing is prefetched.
    Gesture,
}

/// Which thumbnail: a pose from a view of the database's view set, at a pixel size.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ThumbKey {
    /// Pose id.
    pub pose: u32,
    /// View index.
    pub view: u16,
    /// The fitted view instead, in hundredths of a degree (azimuth, elevation, roll), when the
    /// result was re-ranked.
    pub fitted_cdeg: Option<[i32; 3]>,
    /// The refined channels' [`ThumbKey::fingerprint`] when the result is shown refined;
    /// `None` for the pose as captured.
    pub refined: Option<u64>,
    /// Side of the square image, physical pixels.
    pub side_px: u32,
}

impl ThumbKey {
    /// The hundredths of a degree of a view, for [`ThumbKey::fitted_cdeg`].
    pub fn centidegrees(view: &kamae_core::View) -> [i32; 3] {
        let c = |deg: f32| (deg * 100.0).round() as i32;
        [c(view.azimuth_deg), c(view.elevation_deg), c(view.roll_deg)]
    }

    /// A fingerprint of channel values, for [`ThumbKey::refined`]: equal channels give equal
    /// fingerprints (the hash is unseeded, so it is the same in every run).
    pub fn fingerprint(channels: &[f32]) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut hasher = std::collections::hash_map::DefaultHasher::new();
        for value in channels {
            value.to_bits().hash(&mut hasher);
        }
        hasher.finish()
    }
}

/// A thumbnail to render: its key, and the refined channels when it shows a refined pose.
#[derive(Clone, Debug, PartialEq)]
struct Wanted {
    key: ThumbKey,
    channels: Option<Vec<f32>>,
}

/// One lane's to-do list.
#[derive(Default)]
struct Queue {
    wanted: Vec<Wanted>,
    /// The key the lane's thread is rendering.
    current: Option<ThumbKey>,
}

/// One lane's list and the condition its thread waits on. The lanes share no lock, and the UI
/// only tries the drag lane's ([`crate::priority`]).
#[derive(Default)]
struct LaneQueue {
    queue: Mutex<Queue>,
    wake: Condvar,
}

#[derive(Default)]
struct Shared {
    lanes: [LaneQueue; 2],
    quit: AtomicBool,
}

/// A finished rendering, and the lane that rendered it.
type Rendered = (ThumbKey, Result<ColorImage, String>, Lane);

/// The name of the drag lane's thumbnail thread.
pub const DRAG_THREAD_NAME: &str = "kamae-drag-thmb";

/// The thumbnail cache and its worker.
pub struct Thumbnails {
    shared: Arc<Shared>,
    results: Receiver<Rendered>,
    textures: HashMap<ThumbKey, (TextureHandle, u64)>,
    failed: HashMap<ThumbKey, String>,
    wanted: Vec<Wanted>,
    last_sent: Vec<ThumbKey>,
    /// The lane the last list sent went to.
    last_lane: Lane,
    /// Renderings taken in from each lane, in [`Lane::ALL`] order.
    rendered_by_lane: [usize; 2],
    frame: u64,
    /// Cards drawn this frame whose thumbnail was not ready (for the frame log).
    missing_drawn: usize,
    /// Textures uploaded at the start of this frame (for the frame log).
    uploaded: usize,
    /// The key of the texture last uploaded for each pose and size (`side_px`), and when.
    latest_of_pose: HashMap<(u32, u32), (ThumbKey, Instant)>,
    /// This frame's pace.
    pace: Pace,
    /// When this frame started.
    now: Instant,
    /// Cards drawn this frame with a stand-in whose exact thumbnail was not asked for.
    deferred: usize,
    /// Cards drawn this frame with neither their thumbnail nor a stand-in.
    blank_drawn: usize,
    workers: [Option<std::thread::JoinHandle<()>>; 2],
}

impl Thumbnails {
    /// Starts the worker's threads rendering thumbnails of `db`; they ask `ctx` to repaint when
    /// one is done.
    pub fn new(db: Arc<Database>, ctx: egui::Context) -> Thumbnails {
        let shared = Arc::new(Shared::default());
        let (sender, results) = channel();
        let workers = Lane::ALL.map(|lane| {
            let (db, shared) = (Arc::clone(&db), Arc::clone(&shared));
            let ctx = ctx.clone();
            let (name, relay_name) = match lane {
                Lane::Settled => ("kamae-thumbnails", ""),
                Lane::Drag => (DRAG_THREAD_NAME, "kamae-drag-thumb"),
            };
            let hand_over = HandOver::new(lane, relay_name, sender.clone(), move || {
                ctx.request_repaint();
            });
            spawn_in_lane(name, lane, move || {
                worker_loop(&db, lane, &shared, &hand_over)
            })
        });
        Thumbnails {
            shared,
            results,
            textures: HashMap::new(),
            failed: HashMap::new(),
            wanted: Vec::new(),
            last_sent: Vec::new(),
            last_lane: Lane::Settled,
            rendered_by_lane: [0; 2],
            frame: 0,
            missing_drawn: 0,
            uploaded: 0,
            latest_of_pose: HashMap::new(),
            pace: Pace::Settled,
            now: Instant::now(),
            deferred: 0,
            blank_drawn: 0,
            workers,
        }
    }

    /// Takes finished renderings and uploads them. Call once at the start of a frame, with
    /// the frame's pace and its start time.
    pub fn begin_frame(&mut self, ctx: &egui::Context, pace: Pace, now: Instant) {
        self.frame += 1;
        self.missing_drawn = 0;
        self.uploaded = 0;
        self.deferred = 0;
        self.blank_drawn = 0;
        self.pace = pace;
        self.now = now;
        self.wanted.clear();
        while let Ok((key, image, lane)) = self.results.try_recv() {
            self.rendered_by_lane[lane.index()] += 1;
            match image {
                Ok(image) => {
                    let name = format!("thumb-{}-{}-{}", key.pose, key.view, key.side_px);
                    // Nearest, not linear: a thumbnail is rendered at its card's size in
                    // pixels (`side_px`) and drawn at that size, so both give the same pixels,
                    // and on a software rasteriser nearest sampling paints for less.
                    let texture = ctx.load_texture(name, image, TextureOptions::NEAREST);
                    self.textures.insert(key, (texture, self.frame));
                    self.latest_of_pose
                        .insert((key.pose, key.side_px), (key, now));
                    self.uploaded += 1;
                }
                Err(e) => {
                    self.failed.insert(key, e);
                }
            }
        }
    }

    /// The thumbnail for `key` if it is ready, or else the last one rendered of the same pose
    /// at the same size (a stand-in), or `None`. A missing thumbnail is asked for (in call
    /// order: ask for the visible ones first), rendered from `channels` when given (a refined
    /// pose's); during a [`Pace::Gesture`] only when its stand-in is older than
    /// [`GESTURE_REFRESH`] or there is none.
    pub fn get(&mut self, key: ThumbKey, channels: Option<&[f32]>) -> Option<&TextureHandle> {
        if self.failed.contains_key(&key) {
            return None;
        }
        let frame = self.frame;
        if self.textures.contains_key(&key) {
            let (texture, used) = self.textures.get_mut(&key)?;
            *used = frame;
            return Some(texture);
        }
        self.missing_drawn += 1;
        let stand_in = self
            .latest_of_pose
            .get(&(key.pose, key.side_px))
            .copied()
            .filter(|(stand_in, _)| self.textures.contains_key(stand_in));
        let ask = match (self.pace, stand_in) {
            (Pace::Gesture, Some((_, rendered))) => {
                self.now.saturating_duration_since(rendered) >= GESTURE_REFRESH
            }
            _ => true,
        };
        if ask {
            if !self.is_wanted(key) {
                self.wanted.push(Wanted {
                    key,
                    channels: channels.map(<[f32]>::to_vec),
                });
            }
        } else {
            self.deferred += 1;
        }
        let Some((stand_in, _)) = stand_in else {
            self.blank_drawn += 1;
            return None;
        };
        let (texture, used) = self.textures.get_mut(&stand_in)?;
        *used = frame;
        Some(texture)
    }

    /// Asks for `key` at low priority without marking anything shown; from `channels` as
    /// [`get`](Self::get). Nothing is prefetched during a [`Pace::Gesture`].
    pub fn prefetch(&mut self, key: ThumbKey, channels: Option<&[f32]>) {
        if self.pace == Pace::Settled
            && !self.textures.contains_key(&key)
            && !self.failed.contains_key(&key)
            && !self.is_wanted(key)
        {
            self.wanted.push(Wanted {
                key,
                channels: channels.map(<[f32]>::to_vec),
            });
        }
    }

    fn is_wanted(&self, key: ThumbKey) -> bool {
        self.wanted.iter().any(|w| w.key == key)
    }

    /// Why `key` could not be rendered, if it failed.
    pub fn error(&self, key: ThumbKey) -> Option<&str> {
        self.failed.get(&key).map(String::as_str)
    }

    /// Hands this frame's missing thumbnails to the worker and trims the cache. Call once at the
    /// end of a frame. When cards made do with stand-ins, asks `ctx` for a frame once they are
    /// due for a refresh, so that a gesture that ends, or a pen held still, gets its exact
    /// thumbnails without further input.
    pub fn end_frame(&mut self, ctx: &egui::Context) {
        if self.deferred > 0 {
            ctx.request_repaint_after(GESTURE_REFRESH);
        }
        let wanted_keys: Vec<ThumbKey> = self.wanted.iter().map(|w| w.key).collect();
        let drag_lane_alive = self.workers[Lane::Drag.index()]
            .as_ref()
            .is_some_and(|t| !t.is_finished());
        let lane = match self.pace {
            Pace::Gesture if drag_lane_alive => Lane::Drag,
            _ => Lane::Settled,
        };
        if wanted_keys != self.last_sent || lane != self.last_lane {
            let queues = &self.shared.lanes;
            let wanted = |queue: &mut Queue| {
                let current = queue.current;
                queue.wanted.clear();
                queue.wanted.extend(
                    self.wanted
                        .iter()
                        .filter(|w| Some(w.key) != current)
                        .cloned(),
                );
            };
            let other = match lane {
                Lane::Settled => Lane::Drag,
                Lane::Drag => Lane::Settled,
            };
            // The list goes to `lane` and the other lane's is emptied. The drag lane's lock is
            // only tried: its thread may be preempted holding it. A settled list counts as sent
            // whatever its lock says (only a poisoned lock fails, which sending again would not
            // mend).
            let filled = lane
                .lock_from_ui(&queues[lane.index()].queue)
                .map(|mut queue| wanted(&mut queue))
                .is_some();
            if let Some(mut queue) = other.lock_from_ui(&queues[other.index()].queue) {
                queue.wanted.clear();
            }
            let delivered = filled || lane == Lane::Settled;
            for queue in queues {
                queue.wake.notify_all();
            }
            if delivered {
                self.last_sent = wanted_keys;
                self.last_lane = lane;
            } else {
                // Sent again next frame.
                ctx.request_repaint();
            }
        }
        if self.textures.len() > MAX_CACHED_TEXTURES {
            let mut by_age: Vec<(u64, ThumbKey)> = self
                .textures
                .iter()
                .map(|(k, (_, used))| (*used, *k))
                .collect();
            by_age.sort_unstable_by_key(|&(used, _)| used);
            let excess = self.textures.len() - MAX_CACHED_TEXTURES;
            for (_, key) in by_age.into_iter().take(excess) {
                self.textures.remove(&key);
            }
            let textures = &self.textures;
            self.latest_of_pose
                .retain(|_, (key, _)| textures.contains_key(key));
        }
    }

    /// Thumbnails asked for but not ready yet (including the one being rendered).
    pub fn pending(&self) -> usize {
        let busy = self
            .shared
            .lanes
            .iter()
            .map(|lane| {
                lane.queue
                    .try_lock()
                    .map(|q| usize::from(q.current.is_some()))
                    .unwrap_or(1)
            })
            .sum::<usize>();
        self.wanted.len() + busy
    }

    /// Cards drawn this frame with neither their thumbnail nor a stand-in.
    pub fn blank_drawn(&self) -> usize {
        self.blank_drawn
    }

    /// Cards drawn this frame with a stand-in whose exact thumbnail was not asked for yet.
    pub fn deferred(&self) -> usize {
        self.deferred
    }

    /// Thumbnails asked for with [`get`](Self::get) in this frame whose exact image was not
    /// ready (a stand-in may have been drawn).
    pub fn missing_drawn(&self) -> usize {
        self.missing_drawn
    }

    /// Textures uploaded at the start of this frame.
    pub fn uploaded(&self) -> usize {
        self.uploaded
    }

    /// Number of textures in the cache.
    pub fn cached(&self) -> usize {
        self.textures.len()
    }
}

impl Drop for Thumbnails {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        for (lane, shared) in Lane::ALL.iter().zip(&self.shared.lanes) {
            // Under the lock, so that a thread about to wait sees the order to quit; the drag
            // lane's is only tried, and its thread sees the order within
            // [`QUIT_LOOK_INTERVAL`] if it missed the call.
            drop(lane.lock_from_ui(&shared.queue));
            shared.wake.notify_all();
        }
        // The threads finish at most the rendering in progress; don't wait for them.
        for worker in &mut self.workers {
            drop(worker.take());
        }
    }
}

/// One lane's thread: renders the to-do list while it is its lane's; until told to quit.
fn worker_loop(db: &Database, lane: Lane, shared: &Shared, to_ui: &HandOver<Rendered>) {
    let style = RenderStyle::default();
    let own = &shared.lanes[lane.index()];
    let quit = || shared.quit.load(Ordering::SeqCst);
    loop {
        let key = {
            let Ok(mut queue) = own.queue.lock() else {
                return;
            };
            queue.current = None;
            while queue.wanted.is_empty() && !quit() {
                queue = match own.wake.wait_timeout(queue, QUIT_LOOK_INTERVAL) {
                    Ok((q, _)) => q,
                    Err(_) => return,
                };
            }
            if quit() {
                return;
            }
            let wanted = queue.wanted.remove(0);
            queue.current = Some(wanted.key);
            wanted
        };
        let Wanted { key, channels } = key;
        // A bug in the renderer must cost one thumbnail, not the worker (which would leave
        // every later thumbnail blank): the failure is shown in that thumbnail's place.
        let image = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            render_thumbnail(db, key, channels.as_deref(), &style)
        }))
        .unwrap_or_else(|_| Err("the renderer failed on this pose".to_owned()));
        if !to_ui.send((key, image, lane)) {
            return;
        }
    }
}

/// Renders one thumbnail: the pose as captured, or posed with `channels` (a refined pose's).
pub fn render_thumbnail(
    db: &Database,
    key: ThumbKey,
    channels: Option<&[f32]>,
    style: &RenderStyle,
) -> Result<ColorImage, String> {
    let figure = match channels {
        Some(channels) => Figure::of_channels(db, key.pose, channels),
        None => Figure::of_pose(db, key.pose),
    }
    .ok_or_else(|| format!("no pose {}", key.pose))?;
    let view = match key.fitted_cdeg {
        Some([az, el, roll]) => kamae_core::View {
            azimuth_deg: az as f32 / 100.0,
            elevation_deg: el as f32 / 100.0,
            roll_deg: roll as f32 / 100.0,
        },
        None => db
            .views()
            .get(usize::from(key.view))
            .ok_or_else(|| format!("no view {}", key.view))?,
    };
    // A thumbnail is some hundreds of microseconds of rendering: a drag lane's thread gives
    // its core up between two.
    kamae_core::yielding::yield_point();
    let pixmap = render_figure(&figure, &view, key.side_px, key.side_px, style)
        .map_err(|e| e.to_string())?;
    Ok(ColorImage::from_rgba_premultiplied(
        [pixmap.width() as usize, pixmap.height() as usize],
        pixmap.data(),
    ))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn key(pose: u32, view: u16) -> ThumbKey {
        ThumbKey {
            pose,
            view,
            fitted_cdeg: None,
            refined: None,
            side_px: 24,
        }
    }

    /// A context past its first frames, which ask for repaints of their own.
    fn idle_context() -> egui::Context {
        let ctx = egui::Context::default();
        for _ in 0..4 {
            if !ctx.has_requested_repaint() {
                break;
            }
            let mut output = ctx.run_ui(egui::RawInput::default(), |_| {});
            // No renderer takes the font atlas here.
            output.textures_delta.clear();
        }
        assert!(!ctx.has_requested_repaint());
        ctx
    }

    /// Frames (settled) until `key`'s exact thumbnail is uploaded; returns its texture id.
    fn rendered(thumbs: &mut Thumbnails, ctx: &egui::Context, key: ThumbKey) -> egui::TextureId {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            thumbs.begin_frame(ctx, Pace::Settled, Instant::now());
            let id = thumbs.get(key, None).map(TextureHandle::id);
            thumbs.end_frame(ctx);
            if thumbs.textures.contains_key(&key) {
                return id.expect("an uploaded thumbnail is returned");
            }
            assert!(Instant::now() < deadline, "the thumbnail was not rendered");
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    #[test]
    fn a_missing_thumbnail_shows_its_pose_and_a_gesture_asks_for_it_only_when_due() {
        let db = Arc::new(crate::default_database().unwrap());
        let ctx = egui::Context::default();
        let mut thumbs = Thumbnails::new(db, ctx.clone());

        // Nothing of pose 5 yet: nothing to show, and it is asked for.
        thumbs.begin_frame(&ctx, Pace::Settled, Instant::now());
        assert!(thumbs.get(key(5, 0), None).is_none());
        assert!(thumbs.is_wanted(key(5, 0)));
        thumbs.end_frame(&ctx);
        let first = rendered(&mut thumbs, &ctx, key(5, 0));
        let (_, at) = thumbs.latest_of_pose[&(5, 24)];

        // The same pose from another view, mid-gesture: the stand-in, and no new rendering.
        thumbs.begin_frame(&ctx, Pace::Gesture, at + Duration::from_millis(10));
        let shown = thumbs.get(key(5, 1), None).map(TextureHandle::id);
        assert_eq!(shown, Some(first));
        assert!(!thumbs.is_wanted(key(5, 1)));
        assert_eq!((thumbs.missing_drawn(), thumbs.deferred()), (1, 1));
        assert_eq!(thumbs.blank_drawn(), 0);
        // Another size of the pose is no stand-in; a pose never rendered is asked for; and
        // nothing is prefetched.
        let other_size = ThumbKey {
            side_px: 48,
            ..key(5, 0)
        };
        assert!(thumbs.get(other_size, None).is_none());
        assert!(thumbs.is_wanted(other_size));
        assert!(thumbs.get(key(7, 0), None).is_none());
        assert!(thumbs.is_wanted(key(7, 0)));
        assert_eq!(thumbs.blank_drawn(), 2);
        thumbs.prefetch(key(9, 0), None);
        assert!(!thumbs.is_wanted(key(9, 0)));
        // A frame that made do with a stand-in asks for another frame, for when it is due.
        let waker = idle_context();
        thumbs.end_frame(&waker);
        assert!(waker.has_requested_repaint());

        // Once the stand-in is due for a refresh, the exact thumbnail is asked for.
        thumbs.begin_frame(&ctx, Pace::Gesture, at + GESTURE_REFRESH);
        assert_eq!(
            thumbs.get(key(5, 1), None).map(TextureHandle::id),
            Some(first)
        );
        assert!(thumbs.is_wanted(key(5, 1)));
        assert_eq!(thumbs.deferred(), 0);

        // Settled, it is asked for at once, and the rest is prefetched again.
        thumbs.begin_frame(&ctx, Pace::Settled, at + Duration::from_millis(10));
        assert_eq!(
            thumbs.get(key(5, 1), None).map(TextureHandle::id),
            Some(first)
        );
        assert!(thumbs.is_wanted(key(5, 1)));
        thumbs.prefetch(key(9, 0), None);
        assert!(thumbs.is_wanted(key(9, 0)));
        thumbs.end_frame(&ctx);

        // The exact one, once rendered, replaces the stand-in.
        let second = rendered(&mut thumbs, &ctx, key(5, 1));
        assert_ne!(second, first);
        assert_eq!(thumbs.latest_of_pose[&(5, 24)].0, key(5, 1));
        // With nothing deferred, a frame asks for no other.
        thumbs.begin_frame(&ctx, Pace::Gesture, Instant::now());
        assert_eq!(
            thumbs.get(key(5, 1), None).map(TextureHandle::id),
            Some(second)
        );
        let quiet = idle_context();
        thumbs.end_frame(&quiet);
        assert!(!quiet.has_requested_repaint());
    }

    #[test]
    fn a_gestures_thumbnails_come_from_the_drag_lane_and_the_rest_from_the_settled_one() {
        let db = Arc::new(crate::default_database().unwrap());
        let ctx = egui::Context::default();
        let mut thumbs = Thumbnails::new(db, ctx.clone());
        let deadline = Instant::now() + Duration::from_secs(20);
        // A pose with no stand-in, mid-gesture: asked for, and rendered by the drag lane.
        while !thumbs.textures.contains_key(&key(3, 0)) {
            assert!(Instant::now() < deadline, "the drag lane rendered nothing");
            thumbs.begin_frame(&ctx, Pace::Gesture, Instant::now());
            let _ = thumbs.get(key(3, 0), None);
            thumbs.end_frame(&ctx);
            std::thread::sleep(Duration::from_millis(2));
        }
        assert_eq!(thumbs.rendered_by_lane, [0, 1]);
        // Settled, the settled lane renders.
        let _ = rendered(&mut thumbs, &ctx, key(4, 0));
        assert_eq!(thumbs.rendered_by_lane, [1, 1]);
        // When a gesture ends, its list passes to the settled lane though it is the same list.
        let pending = key(6, 0);
        thumbs.begin_frame(&ctx, Pace::Gesture, Instant::now());
        let _ = thumbs.get(pending, None);
        thumbs.end_frame(&ctx);
        assert_eq!(thumbs.last_lane, Lane::Drag);
        thumbs.begin_frame(&ctx, Pace::Settled, Instant::now());
        let _ = thumbs.get(pending, None);
        thumbs.end_frame(&ctx);
        assert_eq!(thumbs.last_lane, Lane::Settled);
        let _ = rendered(&mut thumbs, &ctx, pending);
    }
}
