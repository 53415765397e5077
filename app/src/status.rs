//! Files written in the background, and the machine-readable status for end-to-end tests.
//!
//! When `KAMAE_STATUS_FILE` names a path, the app writes a small JSON there (atomically) after
//! each search: how many joints are placed and where, how many results are shown, how long the
//! search took and the last frame's CPU time, where the canvas is, so a script can tap on it,
//! and the revisions of the sketch, of the last painted frame and of its results, so a script
//! can tell when the screen shows its last input.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender, channel};

/// Environment variable naming the status file.
pub const STATUS_FILE_ENV: &str = "KAMAE_STATUS_FILE";

/// The status file's content.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Status {
    /// Joints placed on the canvas.
    pub joints_placed: usize,
    /// Results in the grid.
    pub results_shown: usize,
    /// Duration of the last search, microseconds.
    pub search_micros: u64,
    /// CPU time of the last frame, milliseconds (`frame.info().cpu_usage`), if known.
    pub frame_cpu_ms: Option<f32>,
    /// Slowest frame CPU time seen while dragging a joint, milliseconds.
    pub drag_frame_cpu_ms_max: Option<f32>,
    /// Poses in the database.
    pub poses: usize,
    /// The canvas rect in logical pixels: `[left, top, right, bottom]`.
    pub canvas_rect: [f32; 4],
    /// Physical pixels per logical pixel.
    pub pixels_per_point: f32,
    /// Search answers shown since the start.
    pub searches: u64,
    /// Each joint's position on screen in logical points (divide window pixels by
    /// `pixels_per_point`), in joint index order; `null` where not placed.
    pub joints_pt: [Option<[f32; 2]>; kamae_core::JOINT_COUNT],
    /// The revision of the sketch, the search settings and the database
    /// ([`crate::search::SearchState::revision`]).
    pub sketch_revision: u64,
    /// The sketch revision the last painted frame was drawn with.
    pub painted_revision: u64,
    /// The revision of the results the last painted frame showed.
    pub painted_results_revision: u64,
    /// The first result's card in logical pixels, `[left, top, right, bottom]`, when on
    /// screen: where a script taps to open a 3D view.
    pub first_result_rect: Option<[f32; 4]>,
    /// The pose the 3D view shows, when open.
    pub viewer_pose: Option<u32>,
}

/// The status file: where it goes, and what was written last, so that a frame writes it only
/// when something a script waits for changed.
#[derive(Debug, Default)]
pub struct StatusFile {
    path: Option<PathBuf>,
    last: Option<Status>,
}

impl StatusFile {
    /// A status file at `path`; `None` writes nothing.
    pub fn new(path: Option<PathBuf>) -> StatusFile {
        StatusFile { path, last: None }
    }

    /// Whether there is a file to write.
    pub fn is_enabled(&self) -> bool {
        self.path.is_some()
    }

    /// Writes `status` through `writer` after a search (`searched`), or when the joints, the
    /// results shown, the canvas, the scale, a revision, the first card or the 3D view's pose
    /// changed since the last write.
    pub fn report(&mut self, status: Status, searched: bool, writer: &BackgroundWriter) {
        let Some(path) = &self.path else {
            return;
        };
        let changed = self.last.as_ref().is_none_or(|last| {
            last.joints_placed != status.joints_placed
                || last.results_shown != status.results_shown
                || last.canvas_rect != status.canvas_rect
                || last.pixels_per_point != status.pixels_per_point
                || last.joints_pt != status.joints_pt
                || last.sketch_revision != status.sketch_revision
                || last.painted_revision != status.painted_revision
                || last.painted_results_revision != status.painted_results_revision
                || last.first_result_rect != status.first_result_rect
                || last.viewer_pose != status.viewer_pose
        });
        if searched || changed {
            if let Ok(bytes) = serde_json::to_vec_pretty(&status) {
                writer.write(path.clone(), bytes);
            }
            self.last = Some(status);
        }
    }
}

/// Writes files on a background thread, newest content per path winning, so the UI thread
/// never waits for a disk.
pub struct BackgroundWriter {
    sender: Option<Sender<(PathBuf, Vec<u8>)>>,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl BackgroundWriter {
    /// Starts the writer thread.
    pub fn new() -> BackgroundWriter {
        let (sender, receiver) = channel();
        let worker = std::thread::Builder::new()
            .name("kamae-writer".to_owned())
            .spawn(move || writer_loop(&receiver))
            .ok();
        BackgroundWriter {
            sender: Some(sender),
            worker,
        }
    }

    /// Queues `bytes` to be written to `path` atomically.
    pub fn write(&self, path: PathBuf, bytes: Vec<u8>) {
        if let Some(sender) = &self.sender {
            let _ = sender.send((path, bytes));
        }
    }

    /// Waits until everything queued is written.
    pub fn flush(&mut self) {
        self.sender = None;
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
        *self = BackgroundWriter::new();
    }
}

impl Default for BackgroundWriter {
    fn default() -> Self {
        BackgroundWriter::new()
    }
}

impl Drop for BackgroundWriter {
    fn drop(&mut self) {
        self.sender = None;
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

fn writer_loop(receiver: &Receiver<(PathBuf, Vec<u8>)>) {
    while let Ok(first) = receiver.recv() {
        // Coalesce: only the newest content of each path is written.
        let mut latest: BTreeMap<PathBuf, Vec<u8>> = BTreeMap::new();
        latest.insert(first.0, first.1);
        while let Ok((path, bytes)) = receiver.try_recv() {
            latest.insert(path, bytes);
        }
        for (path, bytes) in latest {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                let _ = std::fs::create_dir_all(dir);
            }
            let _ = kamae_core::fsutil::write_atomically(&path, &bytes);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn writes_land_and_the_newest_wins() {
        let dir = std::env::temp_dir().join(format!("kamae-writer-{}", std::process::id()));
        let path = dir.join("status.json");
        let mut writer = BackgroundWriter::new();
        for i in 0..50 {
            writer.write(path.clone(), format!("{i}").into_bytes());
        }
        writer.flush();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "49");
        let json = serde_json::to_value(Status::default()).unwrap();
        assert!(json.get("joints_placed").is_some() && json.get("search_micros").is_some());
        assert!(json.get("painted_results_revision").is_some());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
