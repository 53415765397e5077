//! Result thumbnails: rendered by the core's tiny-skia renderer on a worker thread, uploaded as
//! textures on the UI thread, and cached by (pose, view, refined channels, size), so a frame
//! never waits for one. A refined result ("Follow drawing") is rendered from its refined
//! channels, keyed by a fingerprint of them, so a new refinement is a new thumbnail and the
//! same one again is a cache hit.
//!
//! Every frame the UI asks for the thumbnails it shows ([`Thumbnails::get`]); whatever is
//! missing becomes the worker's to-do list, replacing the previous one, so results that
//! scrolled away or were replaced by a new search are never rendered.

use egui::{ColorImage, TextureHandle, TextureOptions};
use kamae_core::Database;
use kamae_core::render::{Figure, RenderStyle, render_figure};
use std::collections::HashMap;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex};

/// Most textures kept; the least recently shown are dropped first.
pub const MAX_CACHED_TEXTURES: usize = 400;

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

#[derive(Default)]
struct Queue {
    wanted: Vec<Wanted>,
    /// The key being rendered.
    current: Option<ThumbKey>,
    quit: bool,
}

struct Shared {
    queue: Mutex<Queue>,
    wake: Condvar,
}

type Rendered = (ThumbKey, Result<ColorImage, String>);

/// The thumbnail cache and its worker.
pub struct Thumbnails {
    shared: Arc<Shared>,
    results: Receiver<Rendered>,
    textures: HashMap<ThumbKey, (TextureHandle, u64)>,
    failed: HashMap<ThumbKey, String>,
    wanted: Vec<Wanted>,
    last_sent: Vec<ThumbKey>,
    frame: u64,
    /// Cards drawn this frame whose thumbnail was not ready (for the frame log).
    missing_drawn: usize,
    /// Textures uploaded at the start of this frame (for the frame log).
    uploaded: usize,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl Thumbnails {
    /// Starts a worker rendering thumbnails of `db`; it asks `ctx` to repaint when one is done.
    pub fn new(db: Arc<Database>, ctx: egui::Context) -> Thumbnails {
        let shared = Arc::new(Shared {
            queue: Mutex::new(Queue::default()),
            wake: Condvar::new(),
        });
        let (sender, results) = channel();
        let worker_shared = Arc::clone(&shared);
        let worker = std::thread::Builder::new()
            .name("kamae-thumbnails".to_owned())
            .spawn(move || worker_loop(&db, &worker_shared, &sender, &ctx))
            .ok();
        Thumbnails {
            shared,
            results,
            textures: HashMap::new(),
            failed: HashMap::new(),
            wanted: Vec::new(),
            last_sent: Vec::new(),
            frame: 0,
            missing_drawn: 0,
            uploaded: 0,
            worker,
        }
    }

    /// Takes finished renderings and uploads them. Call once at the start of a frame.
    pub fn begin_frame(&mut self, ctx: &egui::Context) {
        self.frame += 1;
        self.missing_drawn = 0;
        self.uploaded = 0;
        self.wanted.clear();
        while let Ok((key, image)) = self.results.try_recv() {
            match image {
                Ok(image) => {
                    let name = format!("thumb-{}-{}-{}", key.pose, key.view, key.side_px);
                    let texture = ctx.load_texture(name, image, TextureOptions::LINEAR);
                    self.textures.insert(key, (texture, self.frame));
                    self.uploaded += 1;
                }
                Err(e) => {
                    self.failed.insert(key, e);
                }
            }
        }
    }

    /// The thumbnail for `key` if it is ready; otherwise asks for it (in call order: ask for the
    /// visible ones first), rendered from `channels` when given (a refined pose's).
    pub fn get(&mut self, key: ThumbKey, channels: Option<&[f32]>) -> Option<&TextureHandle> {
        if self.failed.contains_key(&key) {
            return None;
        }
        match self.textures.get_mut(&key) {
            Some((texture, used)) => {
                *used = self.frame;
                Some(texture)
            }
            None => {
                self.missing_drawn += 1;
                if !self.wanted.iter().any(|w| w.key == key) {
                    self.wanted.push(Wanted {
                        key,
                        channels: channels.map(<[f32]>::to_vec),
                    });
                }
                None
            }
        }
    }

    /// Asks for `key` at low priority without marking anything shown; from `channels` as
    /// [`get`](Self::get).
    pub fn prefetch(&mut self, key: ThumbKey, channels: Option<&[f32]>) {
        if !self.textures.contains_key(&key)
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
    /// end of a frame.
    pub fn end_frame(&mut self) {
        let wanted_keys: Vec<ThumbKey> = self.wanted.iter().map(|w| w.key).collect();
        if wanted_keys != self.last_sent {
            if let Ok(mut queue) = self.shared.queue.lock() {
                let current = queue.current;
                queue.wanted.clear();
                queue.wanted.extend(
                    self.wanted
                        .iter()
                        .filter(|w| Some(w.key) != current)
                        .cloned(),
                );
            }
            self.shared.wake.notify_one();
            self.last_sent = wanted_keys;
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
        }
    }

    /// Thumbnails asked for but not ready yet (including the one being rendered).
    pub fn pending(&self) -> usize {
        let busy = self
            .shared
            .queue
            .lock()
            .map(|q| q.current.is_some())
            .unwrap_or(false);
        self.wanted.len() + usize::from(busy)
    }

    /// Thumbnails asked for with [`get`](Self::get) in this frame that were not ready.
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
        if let Ok(mut queue) = self.shared.queue.lock() {
            queue.quit = true;
        }
        self.shared.wake.notify_all();
        // The worker finishes at most the one rendering in progress; don't wait for it.
        drop(self.worker.take());
    }
}

fn worker_loop(db: &Database, shared: &Shared, sender: &Sender<Rendered>, ctx: &egui::Context) {
    let style = RenderStyle::default();
    loop {
        let key = {
            let Ok(mut queue) = shared.queue.lock() else {
                return;
            };
            queue.current = None;
            while queue.wanted.is_empty() && !queue.quit {
                queue = match shared.wake.wait(queue) {
                    Ok(q) => q,
                    Err(_) => return,
                };
            }
            if queue.quit {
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
        if sender.send((key, image)).is_err() {
            return;
        }
        ctx.request_repaint();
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
    let pixmap = render_figure(&figure, &view, key.side_px, key.side_px, style)
        .map_err(|e| e.to_string())?;
    Ok(ColorImage::from_rgba_premultiplied(
        [pixmap.width() as usize, pixmap.height() as usize],
        pixmap.data(),
    ))
}
