//! `kamae`: sketch a stick figure with a pen, get matching 3D poses.
//!
//! ```text
//! kamae [--db FILE] [--synthetic POSES]
//! ```
//! With no arguments it opens the built-in database. `--db FILE` opens another Kamae database;
//! if it cannot be read, the app says why and uses the built-in one. `--synthetic POSES` makes a
//! random database of that many poses (for measuring performance).
//!
//! Environment: `KAMAE_STATE_FILE` overrides where the sketch and settings are kept;
//! `KAMAE_STATUS_FILE` names a file to write a JSON status to after each search (for tests).

use kamae_app::{AppConfig, KamaeApp, Notice, persist, status};
use std::path::PathBuf;
use std::sync::Arc;

const USAGE: &str = "usage: kamae [--db FILE] [--synthetic POSES]

Sketch a stick figure, get matching 3D poses from motion capture.

options:
  --db FILE            open this Kamae database instead of the built-in one
  --synthetic POSES    use a random database of POSES poses (for measuring performance)
  -h, --help           show this help
  -V, --version        show the version

environment:
  KAMAE_STATE_FILE     where the sketch and settings are kept
  KAMAE_STATUS_FILE    write a JSON status here after each search (for tests)";

#[derive(Debug, Default, PartialEq)]
struct Args {
    db: Option<PathBuf>,
    synthetic: Option<usize>,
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
            _ => {
                if let Some(path) = arg.to_str().and_then(|a| a.strip_prefix("--db=")) {
                    parsed.db = Some(PathBuf::from(path));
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
    let mut notices = Vec::new();
    let built_in = || -> anyhow::Result<(kamae_core::Database, String)> {
        let db = kamae_app::default_database()
            .map_err(|e| anyhow::anyhow!("the built-in database is damaged: {e}"))?;
        Ok((db, "built-in".to_owned()))
    };
    let (db, source) = if let Some(n) = args.synthetic {
        (
            kamae_core::synthetic::random_database(n, 1),
            format!("synthetic, {n} poses"),
        )
    } else if let Some(path) = &args.db {
        match kamae_core::Database::load(path) {
            Ok(db) => (db, path.display().to_string()),
            Err(e) => {
                eprintln!("kamae: could not open the database: {e}");
                notices.push(Notice::error(format!(
                    "Could not open the database ({e}); using the built-in one."
                )));
                built_in()?
            }
        }
    } else {
        built_in()?
    };
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    let mut config = AppConfig::new(Arc::new(db), source);
    config.state_path = persist::default_state_path();
    config.status_path = var(status::STATUS_FILE_ENV).map(PathBuf::from);
    config.notices = notices;
    let app = KamaeApp::new(config);

    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("Kamae")
            .with_app_id("kamae")
            .with_inner_size(kamae_app::tokens::WINDOW_INITIAL_SIZE)
            .with_min_inner_size(kamae_app::tokens::WINDOW_MIN_SIZE),
        renderer: eframe::Renderer::Wgpu,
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
    }
}
