//! `kamae`: sketch a stick figure with a pen, get matching 3D poses.
//!
//! ```text
//! kamae [--db FILE] [--synthetic POSES] [--window-size WxH]
//! ```
//! With no arguments it opens the built-in database in a 1280 × 800 window. `--db FILE` opens another Kamae database;
//! if it cannot be read, the app says why and uses the built-in one. `--synthetic POSES` makes a
//! random database of that many poses (for measuring performance). `--window-size WxH` opens
//! the window at that size in logical pixels (at least 800 × 600), e.g. `800x1280` for a
//! portrait tablet.
//!
//! Environment: `KAMAE_STATE_FILE` overrides where the sketch and settings are kept;
//! `KAMAE_STATUS_FILE` names a file to write a JSON status to after each search (for tests);
//! `KAMAE_FRAME_LOG` names a file to append a line per frame to (for measuring, see
//! [`kamae_app::frame_log`]).

use kamae_app::{AppConfig, KamaeApp, PanelBackground, frame_log, persist, status};
use std::path::PathBuf;
use std::sync::Arc;

/// Every allocation of the process, Rust's and (through the `override` feature) the C
/// libraries', goes to mimalloc, for two reasons measured in BENCHMARKS.md ("Shipped: a drag's
/// work in the idle scheduling class"):
/// - it frees a block that another thread allocated without taking a lock, so the UI thread
///   never waits for a drag lane's thread in the idle scheduling class ([`kamae_app::priority`]);
///   glibc's allocator takes the lock of the thread's arena, which a preempted idle-class thread
///   may hold for as long as other programs keep the cores busy;
/// - it keeps freed memory for a second or more before it gives it back to the system, so the
///   memory that a frame frees (Mesa's buffers too) is not faulted in again by the next frame.
///   glibc gave back anything over 128 KiB at once: some 2 MB of fresh pages a frame.
///
/// Its `no_thp` feature keeps it off transparent huge pages: the UI thread's first touch of
/// fresh 2 MiB pages, when the first drag began, made one frame 10 to 20 ms long.
#[cfg(target_os = "linux")]
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const USAGE: &str = "usage: kamae [--db FILE] [--synthetic POSES] [--window-size WxH]

Sketch a stick figure, get matching 3D poses from motion capture.

options:
  --db FILE            open this Kamae database instead of the built-in one
  --synthetic POSES    use a random database of POSES poses (for measuring performance)
  --window-size WxH    open the window at W × H logical pixels (at least 800x600)
  -h, --help           show this help
  -V, --version        show the version

environment:
  KAMAE_STATE_FILE     where the sketch and settings are kept
  KAMAE_STATUS_FILE    write a JSON status here after each search (for tests)
  KAMAE_FRAME_LOG      append a line of timings per frame here (for measuring)";

#[derive(Debug, Default, PartialEq)]
struct Args {
    db: Option<PathBuf>,
    synthetic: Option<usize>,
    window_size: Option<egui::Vec2>,
}

/// The largest window side accepted, logical pixels (beyond any screen).
const WINDOW_SIDE_MAX_PX: f32 = 16384.0;

/// Parses `--window-size`'s value, `WxH` in logical pixels, each side from the window's
/// minimum size up to [`WINDOW_SIDE_MAX_PX`].
fn parse_window_size(value: Option<&str>) -> Result<egui::Vec2, String> {
    let min = kamae_app::tokens::WINDOW_MIN_SIZE;
    let expected = format!(
        "--window-size needs WIDTHxHEIGHT in logical pixels, at least {}x{} (e.g. 800x1280)",
        min.x, min.y
    );
    let Some(value) = value else {
        return Err(expected);
    };
    let side = |s: &str| s.trim().parse::<f32>().ok().filter(|v| v.is_finite());
    let Some((Some(w), Some(h))) = value
        .split_once(['x', 'X', '×'])
        .map(|(w, h)| (side(w), side(h)))
    else {
        return Err(format!("{expected}, not {value:?}"));
    };
    if w < min.x || h < min.y || w > WINDOW_SIDE_MAX_PX || h > WINDOW_SIDE_MAX_PX {
        return Err(format!("{expected}, not {value:?}"));
    }
    Ok(egui::vec2(w, h))
}

fn parse_args(mut args: impl Iterator<Item = std::ffi::OsString>) -> Result<Option<Args>, String> {
    let mut parsed = Args::default();
    while let Some(arg) = args.next() {
        match arg.to_str() {
            Some("-h" | "--help") => {
                println!("{USAGE}");
                return Ok(None);
            }
            Some("-V" | "--version") => {
                println!("kamae {}", env!("CARGO_PKG_VERSION"));
                return Ok(None);
            }
            Some("--db") => {
                let file = args.next().ok_or("--db needs a file")?;
                parsed.db = Some(PathBuf::from(file));
            }
            Some("--synthetic") => {
                let n = args
                    .next()
                    .and_then(|n| n.to_str().and_then(|n| n.parse::<usize>().ok()))
                    .filter(|&n| n > 0 && n <= 5_000_000)
                    .ok_or("--synthetic needs a number of poses (1 to 5000000)")?;
                parsed.synthetic = Some(n);
            }
            Some("--window-size") => {
                let value = args.next();
                parsed.window_size =
                    Some(parse_window_size(value.as_ref().and_then(|v| v.to_str()))?);
            }
            _ => {
                if let Some(path) = arg.to_str().and_then(|a| a.strip_prefix("--db=")) {
                    parsed.db = Some(PathBuf::from(path));
                } else if let Some(size) =
                    arg.to_str().and_then(|a| a.strip_prefix("--window-size="))
                {
                    parsed.window_size = Some(parse_window_size(Some(size))?);
                } else {
                    return Err(format!("unknown argument {}", arg.to_string_lossy()));
                }
            }
        }
    }
    Ok(Some(parsed))
}

fn main() -> anyhow::Result<()> {
    let args = match parse_args(std::env::args_os().skip(1)) {
        Ok(Some(args)) => args,
        Ok(None) => return Ok(()),
        Err(e) => {
            eprintln!("kamae: {e}\n\n{USAGE}");
            std::process::exit(2);
        }
    };
    let built_in = || -> anyhow::Result<(kamae_core::Database, String)> {
        let db = kamae_app::default_database()
            .map_err(|e| anyhow::anyhow!("the built-in database is damaged: {e}"))?;
        Ok((db, "built-in".to_owned()))
    };
    // A `--db` library is read in the background once the window is open (a large one takes
    // seconds); the built-in database stands in, and stays if the file cannot be used.
    let (db, source) = if let Some(n) = args.synthetic {
        (
            kamae_core::synthetic::random_database(n, 1),
            format!("synthetic, {n} poses"),
        )
    } else {
        built_in()?
    };
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    let mut config = AppConfig::new(Arc::new(db), source);
    config.state_path = persist::default_state_path();
    config.status_path = var(status::STATUS_FILE_ENV).map(PathBuf::from);
    config.frame_log_path = var(frame_log::FRAME_LOG_ENV).map(PathBuf::from);
    config.open_at_start = args.db.clone();
    // eframe clears the window to the panels' colour, so they need not paint it again.
    config.panel_background = PanelBackground::Cleared;
    let app = KamaeApp::new(config);

    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("Kamae")
            .with_app_id("kamae")
            .with_inner_size(
                args.window_size
                    .unwrap_or(kamae_app::tokens::WINDOW_INITIAL_SIZE),
            )
            .with_min_inner_size(kamae_app::tokens::WINDOW_MIN_SIZE),
        // OpenGL through egui_glow, not wgpu: on Mesa's software rasteriser (no GPU) egui-wgpu's
        // fragment shader costs about six times as much per frame as egui_glow's, even for a
        // trivial window, and that made every frame 100 ms or more (BENCHMARKS.md, "The app").
        renderer: eframe::Renderer::Glow,
        // egui_glow's dithering adds noise to every fragment to hide banding in gradients. The
        // app paints flat colours, where the noise rounds away, and a software rasteriser pays
        // for it on every pixel of every frame: about a tenth of its time (BENCHMARKS.md, "The
        // app's frames, 2026-12-24, ninth session").
        dithering: false,
        ..Default::default()
    };
    eframe::run_native(
        "Kamae",
        options,
        Box::new(|cc| {
            // Styled before the first frame, so that the first layout is the real one.
            kamae_app::tokens::apply_style(&cc.egui_ctx);
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("could not start the window: {e}"))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    /// The calling thread's minor page faults so far (`/proc/thread-self/stat`, field 10).
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn minor_faults() -> u64 {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
        // Fields after the command name, which is in parentheses, start at field 3.
        let after_name = &stat[stat.rfind(')').unwrap() + 1..];
        after_name
            .split_whitespace()
            .nth(7)
            .unwrap()
            .parse()
            .unwrap()
    }

    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn a_frames_freed_blocks_are_not_faulted_in_again() {
        // A frame's worth of blocks, each touched, freed together: an allocator that gives
        // them back to the system at once (glibc's, past 128 KiB at the top of its heap)
        // faults every page in again in the next round.
        const ROUNDS: usize = 20;
        const BLOCKS: usize = 32;
        const BLOCK_BYTES: usize = 64 << 10;
        let pages_a_round = (BLOCKS * BLOCK_BYTES / 4096) as u64;
        let before = minor_faults();
        for round in 0..ROUNDS {
            let blocks: Vec<Vec<u8>> = (0..BLOCKS)
                .map(|_| vec![round as u8; BLOCK_BYTES])
                .collect();
            drop(std::hint::black_box(blocks));
        }
        let faults = minor_faults() - before;
        assert!(
            faults < 2 * pages_a_round,
            "{faults} faults in {ROUNDS} rounds of {pages_a_round} pages"
        );
    }

    fn parse(args: &[&str]) -> Result<Option<Args>, String> {
        parse_args(args.iter().map(std::ffi::OsString::from))
    }

    #[test]
    fn arguments_parse() {
        assert_eq!(parse(&[]), Ok(Some(Args::default())));
        let db = parse(&["--db", "x.kamae"]).unwrap().unwrap();
        assert_eq!(db.db, Some(PathBuf::from("x.kamae")));
        let db = parse(&["--db=y.kamae"]).unwrap().unwrap();
        assert_eq!(db.db, Some(PathBuf::from("y.kamae")));
        assert!(parse(&["--db"]).is_err());
        assert!(parse(&["--synthetic", "0"]).is_err());
        assert_eq!(
            parse(&["--synthetic", "50"]).unwrap().unwrap().synthetic,
            Some(50)
        );
        assert!(parse(&["--bogus"]).is_err());
        let size = |a: &[&str]| parse(a).map(|a| a.and_then(|a| a.window_size));
        assert_eq!(
            size(&["--window-size", "800x1280"]),
            Ok(Some(egui::vec2(800.0, 1280.0)))
        );
        assert_eq!(
            size(&["--window-size=1920x1080"]),
            Ok(Some(egui::vec2(1920.0, 1080.0)))
        );
        for bad in [
            &["--window-size"][..],
            &["--window-size", "800"],
            &["--window-size", "800x"],
            &["--window-size", "wide"],
            &["--window-size", "640x480"],
            &["--window-size", "800x-5"],
            &["--window-size", "99999x800"],
        ] {
            let err = size(bad).unwrap_err();
            assert!(
                err.contains("--window-size") && err.contains("WIDTHxHEIGHT"),
                "{bad:?}: {err}"
            );
        }
    }
}
