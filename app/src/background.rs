//! Work done on a thread of its own and polled from the UI thread once a frame, so that a frame
//! never waits for a disk or a decoder: a small promise, [`BackgroundTask`].
//!
//! The app loads databases and reference images this way; each load is one task, and its result
//! is taken (once) by the frame that finds it ready.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::time::Duration;

/// How often a frame looks again at a task still running.
pub const POLL_INTERVAL: Duration = Duration::from_millis(50);

/// The outcome of polling a [`BackgroundTask`].
#[must_use]
#[derive(Debug)]
pub enum Poll<T> {
    /// Still running: poll again next frame.
    Pending,
    /// Finished, with the work's value or its error message.
    Ready(Result<T, String>),
    /// The thread ended without a result (it panicked): nothing will come.
    Lost,
}

/// Work running on a background thread whose result is read without blocking.
#[derive(Debug)]
pub struct BackgroundTask<T> {
    receiver: Receiver<Result<T, String>>,
}

impl<T: Send + 'static> BackgroundTask<T> {
    /// Starts `work` on a thread named `thread_name`; the error is the thread's failure to start.
    pub fn spawn(
        thread_name: &str,
        work: impl FnOnce() -> Result<T, String> + Send + 'static,
    ) -> std::io::Result<BackgroundTask<T>> {
        let (sender, receiver) = channel();
        std::thread::Builder::new()
            .name(thread_name.to_owned())
            .spawn(move || {
                // The receiver may be gone (the app dropped the task): the result is not needed.
                let _ = sender.send(work());
            })?;
        Ok(BackgroundTask { receiver })
    }

    /// The result if the work is done; never blocks.
    pub fn poll(&self) -> Poll<T> {
        match self.receiver.try_recv() {
            Ok(result) => Poll::Ready(result),
            Err(TryRecvError::Empty) => Poll::Pending,
            Err(TryRecvError::Disconnected) => Poll::Lost,
        }
    }
}

/// A file being read in the background, with the path it reads (for messages and for saving
/// the app's state while the load is still running).
#[derive(Debug)]
pub struct FileLoad<T> {
    /// The file read.
    pub path: PathBuf,
    /// The load.
    pub task: BackgroundTask<T>,
}

impl<T: Send + 'static> FileLoad<T> {
    /// Starts `load(path)` on a thread named `thread_name`.
    pub fn spawn(
        thread_name: &str,
        path: PathBuf,
        load: impl FnOnce(&Path) -> Result<T, String> + Send + 'static,
    ) -> std::io::Result<FileLoad<T>> {
        let thread_path = path.clone();
        let task = BackgroundTask::spawn(thread_name, move || load(&thread_path))?;
        Ok(FileLoad { path, task })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    fn wait<T: Send + 'static>(task: &BackgroundTask<T>) -> Poll<T> {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match task.poll() {
                Poll::Pending if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                other => return other,
            }
        }
    }

    #[test]
    fn a_task_gives_its_value_or_its_error_once() {
        let task = BackgroundTask::spawn("test-ok", || Ok(7)).unwrap();
        assert!(matches!(wait(&task), Poll::Ready(Ok(7))));
        // The one result was taken; the thread is gone.
        assert!(matches!(task.poll(), Poll::Lost));
        let failed = BackgroundTask::<u8>::spawn("test-err", || Err("no".to_owned())).unwrap();
        assert!(matches!(wait(&failed), Poll::Ready(Err(e)) if e == "no"));
    }

    #[test]
    fn a_file_load_reads_its_path() {
        let load = FileLoad::spawn("test-file", PathBuf::from("a/b"), |p| {
            Ok(p.display().to_string())
        })
        .unwrap();
        assert_eq!(load.path, PathBuf::from("a/b"));
        assert!(matches!(wait(&load.task), Poll::Ready(Ok(s)) if s == "a/b"));
    }
}
