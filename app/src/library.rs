//! The pose database searched: the one in use, where it came from, and one being read in the
//! background to replace it. A file that cannot be read leaves the one in use in place.

use crate::background::{FileLoad, POLL_INTERVAL, Poll};
use kamae_core::Database;
use std::path::PathBuf;
use std::sync::Arc;

/// The database file extension.
pub const DB_EXTENSIONS: &[&str] = &["kamae"];

/// What a finished database load did.
#[must_use]
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LibraryEvent {
    /// The database at `path`, of `poses` poses, replaced the one in use.
    Opened {
        /// The file opened.
        path: PathBuf,
        /// Its poses.
        poses: usize,
    },
    /// The file could not be used; the database in use stays.
    Failed {
        /// Why.
        error: String,
    },
}

/// The database in use and its loads.
pub struct Library {
    database: Arc<Database>,
    source: String,
    generation: u64,
    loading: Option<FileLoad<Database>>,
    /// Whether the search waits for the load under way (a library opened at start-up).
    search_waits: bool,
}

impl Library {
    /// `database`, which came from `source` ("built-in" or a path).
    pub fn new(database: Arc<Database>, source: String) -> Library {
        Library {
            database,
            source,
            generation: 0,
            loading: None,
            search_waits: false,
        }
    }

    /// The database in use.
    pub fn database(&self) -> &Arc<Database> {
        &self.database
    }

    /// Where it came from, for the About box.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Bumped each time another database replaces the one in use.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// True while a database is being read.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    /// Starts reading `path` in the background. The error is the thread's failure to start.
    pub fn open(&mut self, path: PathBuf) -> std::io::Result<()> {
        self.loading = Some(FileLoad::spawn("kamae-db-loader", path, |path| {
            Database::load(path).map_err(|e| e.to_string())
        })?);
        self.search_waits = false;
        Ok(())
    }

    /// Starts reading `path` at start-up (`kamae --db FILE`), so that the window opens at once
    /// however large the library: until it is read the search waits ([`Library::search_waits`])
    /// rather than search the database in use, which only stands in (and stays if the file
    /// cannot be used).
    pub fn open_at_start(&mut self, path: PathBuf) -> std::io::Result<()> {
        self.open(path)?;
        self.search_waits = true;
        Ok(())
    }

    /// True while the library opened at start-up is being read: the search must wait for it.
    pub fn search_waits(&self) -> bool {
        self.search_waits && self.loading.is_some()
    }

    /// Replaces the database in use once a load is done; says what happened, if anything.
    pub fn poll(&mut self, ctx: &egui::Context) -> Option<LibraryEvent> {
        let load = self.loading.as_ref()?;
        match load.task.poll() {
            Poll::Ready(Ok(database)) => {
                let path = load.path.clone();
                self.loading = None;
                self.search_waits = false;
                let poses = database.pose_count();
                self.database = Arc::new(database);
                self.source = path.display().to_string();
                self.generation += 1;
                ctx.request_repaint();
                Some(LibraryEvent::Opened { path, poses })
            }
            Poll::Ready(Err(error)) => {
                self.loading = None;
                self.search_waits = false;
                ctx.request_repaint();
                Some(LibraryEvent::Failed { error })
            }
            Poll::Pending => {
                ctx.request_repaint_after(POLL_INTERVAL);
                None
            }
            Poll::Lost => {
                self.loading = None;
                self.search_waits = false;
                None
            }
        }
    }
}
