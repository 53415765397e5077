//! A per-frame log for measuring the app (`bench/app_latency.sh`), off unless
//! `KAMAE_FRAME_LOG=FILE` is set.
//!
//! Each frame appends one tab-separated line to FILE (a header line first). Lines go through a
//! channel to a thread that writes them with a buffered writer and flushes whenever no line
//! came for [`FLUSH_AFTER_IDLE`], so the UI thread never touches the disk and a killed app
//! loses at most the last fraction of a second. All times are milliseconds since the app
//! created the log, in one clock ([`Instant`]).
//!
//! The columns:
//! * `frame`: the frame index, from 0.
//! * `t_ms`: when the frame started (before the panels were drawn).
//! * `ui_ms`: the time [`crate::KamaeApp::app_ui`] took in this frame (layout, input, panels,
//!   not tessellation or painting).
//! * `prev_cpu_ms`: eframe's `frame.info().cpu_usage` as seen in this frame, which is the
//!   *previous* frame's CPU time including tessellation (empty if unknown).
//! * `gesture`: 1 if a press or a drag on the canvas was in progress at the start or the end
//!   of the frame.
//! * `painted_sketch_rev`: the sketch revision the panels were drawn with.
//! * `painted_results_rev`: the revision of the results the panels showed (the results list
//!   and the match overlay).
//! * `sketch_rev_end`: the sketch revision at the end of the frame (after the canvas took its
//!   input), the revision the screen has to catch up with.
//! * `thumbs_ready`: 1 if every result card drawn in this frame had its thumbnail.
//! * `thumbs_missing`: how many drawn cards were waiting for their thumbnail (a card may show
//!   the last thumbnail of the same pose meanwhile, see [`crate::thumbs`]).
//! * `release_ms`: the start time of the last frame whose input held a primary pointer
//!   release (egui's `PointerButton { pressed: false }`), empty before the first.
//! * `release_seen`: 1 if this frame's input held a release.
//! * `search_us`: the duration of the last search shown, microseconds.
//! * `thumbs_uploaded`: thumbnail textures uploaded at the start of the frame.
//! * `thumbs_blank`: drawn cards with no image at all (neither their thumbnail nor a stand-in).
//! * `ui_run_ms`, `ui_wait_ms`: while [`crate::KamaeApp::app_ui`] ran, the time the UI thread
//!   was on a core, and the time it was ready to run but waited for one (the kernel's
//!   `/proc/thread-self/schedstat`; empty where there is none). So `ui_ms` is about their sum
//!   plus any time the thread slept.
//! * `prev_run_ms`, `prev_wait_ms`: the same two, from the start of the previous frame to the
//!   start of this one: the previous frame's UI code, tessellation, painting and buffer swap,
//!   and the wait for events. They are what eframe's `prev_cpu_ms` splits into: the thread's own
//!   work, and the time other threads held both cores.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::{Duration, Instant};

/// Environment variable naming the frame log.
pub const FRAME_LOG_ENV: &str = "KAMAE_FRAME_LOG";

/// How long the writer waits without a new line before it flushes to the file.
pub const FLUSH_AFTER_IDLE: Duration = Duration::from_millis(200);

/// The header line (the column names, see the module docs).
pub const HEADER: &str = "frame\tt_ms\tui_ms\tprev_cpu_ms\tgesture\tpainted_sketch_rev\t\
painted_results_rev\tsketch_rev_end\tthumbs_ready\tthumbs_missing\trelease_ms\trelease_seen\t\
search_us\tthumbs_uploaded\tthumbs_blank\tui_run_ms\tui_wait_ms\tprev_run_ms\tprev_wait_ms";

/// One frame's measurements.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameRecord {
    /// When the frame started, milliseconds since the log was created.
    pub t_ms: f64,
    /// The time the app's UI code took, milliseconds.
    pub ui_ms: f64,
    /// eframe's CPU time of the previous frame, milliseconds.
    pub prev_cpu_ms: Option<f32>,
    /// Whether a press or drag was in progress at the start or end of the frame.
    pub gesture: bool,
    /// The sketch revision the panels were drawn with.
    pub painted_sketch_rev: u64,
    /// The results revision the panels showed.
    pub painted_results_rev: u64,
    /// The sketch revision at the end of the frame.
    pub sketch_rev_end: u64,
    /// Result cards drawn without their thumbnail.
    pub thumbs_missing: usize,
    /// Thumbnail textures uploaded at the start of the frame.
    pub thumbs_uploaded: usize,
    /// Drawn cards with no image at all.
    pub thumbs_blank: usize,
    /// Whether this frame's input held a primary pointer release.
    pub release_seen: bool,
    /// The duration of the last search shown, microseconds.
    pub search_us: u64,
    /// The UI thread's scheduler times when the UI code started.
    pub thread_at_start: Option<ThreadTimes>,
    /// The UI thread's scheduler times when the UI code ended.
    pub thread_at_end: Option<ThreadTimes>,
}

/// The scheduler's running totals for one thread, nanoseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ThreadTimes {
    /// Time spent on a core.
    pub run_ns: u64,
    /// Time spent ready to run, waiting for a core.
    pub wait_ns: u64,
}

impl ThreadTimes {
    /// The calling thread's totals, from `/proc/thread-self/schedstat` (Linux); `None` where
    /// the file is missing or not as expected.
    pub fn of_current_thread() -> Option<ThreadTimes> {
        let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
        ThreadTimes::parse(&text)
    }

    /// Parses a `schedstat` line: run time, wait time (nanoseconds) and time slices.
    fn parse(text: &str) -> Option<ThreadTimes> {
        let mut fields = text.split_ascii_whitespace();
        let run_ns = fields.next()?.parse().ok()?;
        let wait_ns = fields.next()?.parse().ok()?;
        Some(ThreadTimes { run_ns, wait_ns })
    }

    /// `(run, wait)` from `earlier` to `self`, milliseconds.
    fn since_ms(self, earlier: ThreadTimes) -> (f64, f64) {
        let ms = |later: u64, before: u64| later.saturating_sub(before) as f64 / 1e6;
        (
            ms(self.run_ns, earlier.run_ns),
            ms(self.wait_ns, earlier.wait_ns),
        )
    }
}

/// The frame log: a clock, a frame counter and the channel to the writer thread.
pub struct FrameLog {
    start: Instant,
    frame: u64,
    last_release_ms: Option<f64>,
    last_thread_at_start: Option<ThreadTimes>,
    sender: Option<Sender<String>>,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl FrameLog {
    /// A log appending to `path`; `None` (or a file that cannot be opened) logs nothing.
    pub fn new(path: Option<&Path>) -> FrameLog {
        let mut log = FrameLog {
            start: Instant::now(),
            frame: 0,
            last_release_ms: None,
            last_thread_at_start: None,
            sender: None,
            worker: None,
        };
        let Some(path) = path else {
            return log;
        };
        let file = match std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
        {
            Ok(file) => file,
            Err(e) => {
                eprintln!("kamae: cannot open the frame log {}: {e}", path.display());
                return log;
            }
        };
        let (sender, receiver) = channel();
        let path: PathBuf = path.to_path_buf();
        log.worker = std::thread::Builder::new()
            .name("kamae-frame-log".to_owned())
            .spawn(move || writer_loop(file, &receiver, &path))
            .ok();
        if log.worker.is_some() {
            let _ = sender.send(HEADER.to_owned());
            log.sender = Some(sender);
        }
        log
    }

    /// Whether lines are written.
    pub fn is_enabled(&self) -> bool {
        self.sender.is_some()
    }

    /// Milliseconds since the log was created.
    pub fn now_ms(&self) -> f64 {
        self.start.elapsed().as_secs_f64() * 1000.0
    }

    /// Appends `record` as the next frame's line.
    pub fn record(&mut self, record: &FrameRecord) {
        let Some(sender) = &self.sender else {
            return;
        };
        if record.release_seen {
            self.last_release_ms = Some(record.t_ms);
        }
        let line = format_line(
            self.frame,
            record,
            self.last_release_ms,
            self.last_thread_at_start,
        );
        self.last_thread_at_start = record.thread_at_start;
        self.frame += 1;
        let _ = sender.send(line);
    }
}

impl Drop for FrameLog {
    fn drop(&mut self) {
        // Closing the channel ends the writer, which flushes.
        self.sender = None;
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

/// One line of the log (no newline).
fn format_line(
    frame: u64,
    r: &FrameRecord,
    last_release_ms: Option<f64>,
    last_thread_at_start: Option<ThreadTimes>,
) -> String {
    let opt = |v: Option<String>| v.unwrap_or_default();
    let pair = |later: Option<ThreadTimes>, earlier: Option<ThreadTimes>| match (later, earlier) {
        (Some(later), Some(earlier)) => {
            let (run_ms, wait_ms) = later.since_ms(earlier);
            (format!("{run_ms:.3}"), format!("{wait_ms:.3}"))
        }
        _ => (String::new(), String::new()),
    };
    let (ui_run, ui_wait) = pair(r.thread_at_end, r.thread_at_start);
    let (prev_run, prev_wait) = pair(r.thread_at_start, last_thread_at_start);
    format!(
        "{frame}\t{:.3}\t{:.3}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{ui_run}\t{ui_wait}\t\
         {prev_run}\t{prev_wait}",
        r.t_ms,
        r.ui_ms,
        opt(r.prev_cpu_ms.map(|ms| format!("{ms:.3}"))),
        u8::from(r.gesture),
        r.painted_sketch_rev,
        r.painted_results_rev,
        r.sketch_rev_end,
        u8::from(r.thumbs_missing == 0),
        r.thumbs_missing,
        opt(last_release_ms.map(|ms| format!("{ms:.3}"))),
        u8::from(r.release_seen),
        r.search_us,
        r.thumbs_uploaded,
        r.thumbs_blank,
    )
}

fn writer_loop(file: std::fs::File, receiver: &Receiver<String>, path: &Path) {
    let mut out = std::io::BufWriter::new(file);
    let mut failed = false;
    let mut report = |e: std::io::Error| {
        if !failed {
            eprintln!("kamae: cannot write the frame log {}: {e}", path.display());
            failed = true;
        }
    };
    loop {
        match receiver.recv_timeout(FLUSH_AFTER_IDLE) {
            Ok(line) => {
                if let Err(e) = writeln!(out, "{line}") {
                    report(e);
                }
            }
            Err(RecvTimeoutError::Timeout) => {
                if let Err(e) = out.flush() {
                    report(e);
                }
            }
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    if let Err(e) = out.flush() {
        report(e);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn lines_have_every_column_and_land_in_the_file() {
        let path = std::env::temp_dir().join(format!("kamae-frame-log-{}.tsv", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let mut log = FrameLog::new(Some(&path));
        assert!(log.is_enabled());
        log.record(&FrameRecord {
            t_ms: 1.0,
            gesture: true,
            thumbs_missing: 2,
            ..FrameRecord::default()
        });
        log.record(&FrameRecord {
            t_ms: 2.5,
            release_seen: true,
            prev_cpu_ms: Some(3.0),
            thread_at_start: Some(ThreadTimes {
                run_ns: 5_000_000,
                wait_ns: 1_000_000,
            }),
            thread_at_end: Some(ThreadTimes {
                run_ns: 6_500_000,
                wait_ns: 1_250_000,
            }),
            ..FrameRecord::default()
        });
        drop(log);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let lines: Vec<Vec<&str>> = text.lines().map(|l| l.split('\t').collect()).collect();
        let columns = HEADER.split('\t').count();
        assert_eq!(lines.len(), 3);
        assert!(lines.iter().all(|l| l.len() == columns), "{text}");
        let column = |name: &str| HEADER.split('\t').position(|c| c == name).unwrap();
        assert_eq!(lines[1][column("gesture")], "1");
        assert_eq!(lines[1][column("thumbs_ready")], "0");
        assert_eq!(lines[1][column("release_ms")], "");
        assert_eq!(lines[2][column("release_ms")], "2.500");
        assert_eq!(lines[2][column("prev_cpu_ms")], "3.000");
        assert_eq!(lines[2][column("frame")], "1");
        assert_eq!(lines[2][column("ui_run_ms")], "1.500");
        assert_eq!(lines[2][column("ui_wait_ms")], "0.250");
        // The first frame had no thread times, so there is no interval to the second.
        assert_eq!(lines[2][column("prev_run_ms")], "");
        assert_eq!(lines[1][column("ui_run_ms")], "");
    }

    #[test]
    fn schedstat_lines_parse_and_bad_ones_do_not() {
        assert_eq!(
            ThreadTimes::parse("375825418 1443527 74\n"),
            Some(ThreadTimes {
                run_ns: 375_825_418,
                wait_ns: 1_443_527
            })
        );
        assert_eq!(ThreadTimes::parse("12"), None);
        assert_eq!(ThreadTimes::parse("a b c"), None);
        #[cfg(target_os = "linux")]
        assert!(ThreadTimes::of_current_thread().is_some());
    }

    #[test]
    fn no_path_logs_nothing() {
        let mut log = FrameLog::new(None);
        assert!(!log.is_enabled());
        log.record(&FrameRecord::default());
    }
}
