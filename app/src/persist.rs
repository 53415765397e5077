//! What survives a restart: the sketch and the settings, as a small JSON file in the platform's
//! configuration folder (or wherever `KAMAE_STATE_FILE` says), written atomically.
//!
//! A missing file starts clean; a corrupt one starts clean too, and the app says so. Unknown
//! fields are ignored and missing ones take their defaults, so older and newer builds can share
//! a state file.

use crate::status::BackgroundWriter;
use glam::Vec2;
use kamae_core::{JOINT_COUNT, Sketch};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Environment variable that overrides the state file's path (for tests).
pub const STATE_FILE_ENV: &str = "KAMAE_STATE_FILE";

/// The state file's version; a file with another version is ignored.
pub const STATE_VERSION: u32 = 1;

/// Largest state file read, bytes (a real one is well under 10 KB).
const MAX_STATE_BYTES: u64 = 1 << 20;

/// Search settings the artist can change.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SearchSettings {
    /// How many distinct poses to show.
    pub result_count: usize,
    /// The near-tie tolerance, as a fraction of the sketch's torso length.
    pub tolerance: f32,
    /// Re-rank the bit search's candidates by a continuous fit of the camera (measured best:
    /// EVALUATION.md); off gives the paper's ranking at the stored views.
    pub rerank: bool,
    /// Also match the sketch with its sides swapped, for drawings whose left and right are
    /// unsure (`RerankOptions::mirrored`; needs `rerank`).
    pub mirrored: bool,
    /// Bend the first results into the drawn pose (`kamae_core::refine`; needs `rerank`) and
    /// show them that way; off shows every result as captured.
    pub follow_drawing: bool,
}

impl Default for SearchSettings {
    fn default() -> Self {
        SearchSettings {
            result_count: 60,
            tolerance: 0.0,
            rerank: true,
            mirrored: false,
            follow_drawing: true,
        }
    }
}

impl SearchSettings {
    /// Fewest results the slider offers.
    pub const MIN_RESULTS: usize = 1;
    /// Most results the slider offers.
    pub const MAX_RESULTS: usize = 500;
    /// Largest tolerance the slider offers.
    pub const MAX_TOLERANCE: f32 = 0.25;

    /// The settings with every value in range.
    pub fn clamped(self) -> SearchSettings {
        SearchSettings {
            result_count: self
                .result_count
                .clamp(Self::MIN_RESULTS, Self::MAX_RESULTS),
            tolerance: if self.tolerance.is_finite() {
                self.tolerance.clamp(0.0, Self::MAX_TOLERANCE)
            } else {
                0.0
            },
            rerank: self.rerank,
            mirrored: self.mirrored,
            follow_drawing: self.follow_drawing,
        }
    }
}

/// Everything the app remembers besides the sketch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// Search settings.
    pub search: SearchSettings,
    /// The reference image under the sketch, if any.
    pub reference_image: Option<PathBuf>,
    /// Opacity of the reference image, 0 to 1.
    pub reference_opacity: f32,
    /// Canvas zoom (1 is canvas-space logical pixels).
    pub canvas_zoom: f32,
    /// Canvas pan, logical pixels.
    pub canvas_pan: [f32; 2],
    /// Whether the selected result is drawn over the sketch.
    pub show_match_on_sketch: bool,
    /// Whether the sketch is drawn over the 3D view.
    pub show_sketch_in_3d: bool,
    /// Long side of exported PNGs, pixels.
    pub export_side_px: u32,
    /// Seconds either side of the selected pose that the scrubber spans and a BVH clip holds.
    pub clip_seconds: f32,
    /// The folder the file dialog opened last.
    pub last_folder: Option<PathBuf>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            search: SearchSettings::default(),
            reference_image: None,
            reference_opacity: 0.5,
            canvas_zoom: 1.0,
            canvas_pan: [0.0, 0.0],
            show_match_on_sketch: true,
            show_sketch_in_3d: false,
            export_side_px: 1024,
            clip_seconds: 2.0,
            last_folder: None,
        }
    }
}

impl Settings {
    /// Most seconds either side a clip spans ([`Settings::clip_seconds`]).
    pub const MAX_CLIP_SECONDS: f32 = 10.0;
}

/// The state file's content.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PersistedState {
    /// [`STATE_VERSION`].
    pub version: u32,
    /// Placed joints by joint index, canvas space.
    pub sketch: [Option<[f32; 2]>; JOINT_COUNT],
    /// Settings.
    pub settings: Settings,
}

impl Default for PersistedState {
    fn default() -> Self {
        PersistedState {
            version: STATE_VERSION,
            sketch: [None; JOINT_COUNT],
            settings: Settings::default(),
        }
    }
}

impl PersistedState {
    /// The state of a sketch and settings.
    pub fn new(sketch: &Sketch, settings: &Settings) -> PersistedState {
        PersistedState {
            version: STATE_VERSION,
            sketch: sketch.map(|p| p.map(|p| [p.x, p.y])),
            settings: settings.clone(),
        }
    }

    /// The sketch, with non-finite positions dropped.
    pub fn sketch(&self) -> Sketch {
        self.sketch.map(|p| {
            p.map(|[x, y]| Vec2::new(x, y))
                .filter(|p| p.is_finite() && p.abs().max_element() < 1e7)
        })
    }

    /// The settings, with every value in range.
    pub fn settings(&self) -> Settings {
        let s = &self.settings;
        let finite_or = |v: f32, d: f32| if v.is_finite() { v } else { d };
        Settings {
            search: s.search.clamped(),
            reference_opacity: finite_or(s.reference_opacity, 0.5).clamp(0.0, 1.0),
            canvas_zoom: finite_or(s.canvas_zoom, 1.0).clamp(
                crate::canvas::CanvasTransform::MIN_ZOOM,
                crate::canvas::CanvasTransform::MAX_ZOOM,
            ),
            canvas_pan: s.canvas_pan.map(|v| finite_or(v, 0.0).clamp(-1e5, 1e5)),
            export_side_px: s.export_side_px.clamp(16, kamae_core::render::MAX_SIDE_PX),
            clip_seconds: finite_or(s.clip_seconds, 2.0).clamp(0.0, Settings::MAX_CLIP_SECONDS),
            ..s.clone()
        }
    }

    /// Serialises to pretty JSON.
    pub fn to_json(&self) -> Vec<u8> {
        serde_json::to_vec_pretty(self).unwrap_or_default()
    }
}

/// The outcome of reading a state file.
#[derive(Debug)]
pub enum LoadedState {
    /// There was no file: a first start.
    Missing,
    /// The file was read.
    Loaded(PersistedState),
    /// The file exists but could not be used; the message says why.
    Unusable(String),
}

/// Reads a state file.
pub fn load_state(path: &Path) -> LoadedState {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return LoadedState::Missing,
        Err(e) => return LoadedState::Unusable(format!("{}: {e}", path.display())),
    };
    if meta.len() > MAX_STATE_BYTES {
        return LoadedState::Unusable(format!(
            "{}: {} bytes is too large for a state file",
            path.display(),
            meta.len()
        ));
    }
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => return LoadedState::Unusable(format!("{}: {e}", path.display())),
    };
    match serde_json::from_slice::<PersistedState>(&bytes) {
        Ok(state) if state.version == STATE_VERSION => LoadedState::Loaded(state),
        Ok(state) => LoadedState::Unusable(format!(
            "{}: state version {} is not {STATE_VERSION}",
            path.display(),
            state.version
        )),
        Err(e) => LoadedState::Unusable(format!("{}: {e}", path.display())),
    }
}

/// Writes a state file atomically, creating its folder.
pub fn save_state(path: &Path, state: &PersistedState) -> std::io::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    // A temporary file left by an earlier run that died mid-save is removed first (only dead
    // processes' files of this very path are), so crashes never pile files up.
    let _ = kamae_core::fsutil::remove_stale_temp_files(path);
    kamae_core::fsutil::write_atomically(path, &state.to_json())
}

/// How long after the last change the state is saved.
pub const SAVE_DELAY: Duration = Duration::from_millis(700);

/// Keeping the state file up to date: where it is, what it holds, and since when the app's
/// state differs from it.
#[derive(Debug, Default)]
pub struct Persistence {
    path: Option<PathBuf>,
    saved: Option<PersistedState>,
    last_change: Option<Instant>,
}

impl Persistence {
    /// The state kept at `path`; `None` keeps nothing.
    pub fn new(path: Option<PathBuf>) -> Persistence {
        Persistence {
            path,
            saved: None,
            last_change: None,
        }
    }

    /// Whether there is a state file.
    pub fn is_enabled(&self) -> bool {
        self.path.is_some()
    }

    /// Reads the state file (missing when there is none).
    pub fn load(&self) -> LoadedState {
        match &self.path {
            Some(path) => load_state(path),
            None => LoadedState::Missing,
        }
    }

    /// Records that the file holds `state` (as restored from it).
    pub fn mark_saved(&mut self, state: PersistedState) {
        self.saved = Some(state);
    }

    /// Writes `state` now, waiting for the disk (on exit).
    pub fn save_now(&mut self, state: PersistedState) -> std::io::Result<()> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        save_state(path, &state)?;
        self.saved = Some(state);
        Ok(())
    }

    /// Writes `state` through `writer` once it has differed from the file for [`SAVE_DELAY`].
    /// Returns when to look again, if the state is waiting to be written.
    #[must_use]
    pub fn save_when_settled(
        &mut self,
        state: PersistedState,
        writer: &BackgroundWriter,
    ) -> Option<Duration> {
        let path = self.path.as_ref()?;
        if self.saved.as_ref() == Some(&state) {
            return None;
        }
        let now = Instant::now();
        let since = *self.last_change.get_or_insert(now);
        if now.duration_since(since) < SAVE_DELAY {
            return Some(SAVE_DELAY);
        }
        writer.write(path.clone(), state.to_json());
        self.saved = Some(state);
        self.last_change = None;
        None
    }
}

/// The state file's path: `KAMAE_STATE_FILE` if set, else `state.json` in the platform's
/// configuration folder. `None` when no folder can be found.
pub fn default_state_path() -> Option<PathBuf> {
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    if let Some(path) = var(STATE_FILE_ENV) {
        return Some(PathBuf::from(path));
    }
    config_dir(&var).map(|dir| dir.join("state.json"))
}

/// Kamae's configuration folder for this platform, from environment variables alone.
fn config_dir(var: &dyn Fn(&str) -> Option<std::ffi::OsString>) -> Option<PathBuf> {
    if cfg!(target_os = "windows") {
        return var("APPDATA").map(|d| PathBuf::from(d).join("Kamae"));
    }
    if cfg!(target_os = "macos") {
        return var("HOME").map(|h| {
            PathBuf::from(h)
                .join("Library")
                .join("Application Support")
                .join("Kamae")
        });
    }
    var("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| var("HOME").map(|h| PathBuf::from(h).join(".config")))
        .map(|d| d.join("kamae"))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips_and_bad_files_are_reported() {
        let dir = std::env::temp_dir().join(format!("kamae-persist-{}", std::process::id()));
        let path = dir.join("nested").join("state.json");
        assert!(matches!(load_state(&path), LoadedState::Missing));
        let mut sketch: Sketch = [None; JOINT_COUNT];
        sketch[1] = Some(Vec2::new(3.0, -4.5));
        let settings = Settings {
            reference_opacity: 0.25,
            ..Settings::default()
        };
        save_state(&path, &PersistedState::new(&sketch, &settings)).unwrap();
        let LoadedState::Loaded(state) = load_state(&path) else {
            panic!("expected a loaded state");
        };
        assert_eq!(state.sketch(), sketch);
        assert_eq!(state.settings(), settings);
        std::fs::write(&path, b"{ not json").unwrap();
        assert!(matches!(load_state(&path), LoadedState::Unusable(_)));
        std::fs::write(&path, br#"{"version": 99}"#).unwrap();
        assert!(matches!(load_state(&path), LoadedState::Unusable(_)));
        // Out-of-range values are clamped, unknown fields ignored, missing ones defaulted.
        std::fs::write(
            &path,
            br#"{"version": 1, "extra": true, "settings": {"reference_opacity": 7.0, "clip_seconds": -3.0, "search": {"result_count": 0}}}"#,
        )
        .unwrap();
        let LoadedState::Loaded(state) = load_state(&path) else {
            panic!("expected a loaded state");
        };
        assert_eq!(state.settings().reference_opacity, 1.0);
        assert_eq!(state.settings().search.result_count, 1);
        assert_eq!(state.settings().clip_seconds, 0.0);
        assert_eq!(state.sketch(), [None; JOINT_COUNT]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn config_dir_follows_the_platform_variables() {
        let env = |name: &str| match name {
            "HOME" => Some(std::ffi::OsString::from("/home/a")),
            "APPDATA" => Some(std::ffi::OsString::from("C:\\Users\\a\\AppData\\Roaming")),
            _ => None,
        };
        let dir = config_dir(&env).unwrap();
        assert!(dir.ends_with("kamae") || dir.ends_with("Kamae"));
    }
}
