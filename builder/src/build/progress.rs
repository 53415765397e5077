//! Progress bars and spinners on standard error, hidden unless the build asks for them.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::time::Duration;

/// Makes the progress bars of a build: real ones when `enabled`, hidden ones otherwise (so the
/// steps need not ask).
pub(super) struct Progress {
    /// Whether to draw anything.
    pub enabled: bool,
}

impl Progress {
    /// A bar of `len` steps (bytes when `bytes`, shown as sizes) labelled `message`.
    pub fn bar(&self, len: u64, message: &'static str, bytes: bool) -> ProgressBar {
        if !self.enabled {
            return ProgressBar::hidden();
        }
        let template = if bytes {
            "{msg:>20} [{bar:40}] {binary_bytes}/{binary_total_bytes} {elapsed}/{duration}"
        } else {
            "{msg:>20} [{bar:40}] {human_pos}/{human_len} {elapsed}/{duration}"
        };
        let style = ProgressStyle::with_template(template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
        bar.set_style(style);
        bar.set_message(message);
        bar
    }

    /// A spinner labelled `message`, for a step whose length is not known.
    pub fn spinner(&self, message: &'static str) -> ProgressBar {
        if !self.enabled {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{msg:>20} {spinner} {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.set_message(message);
        bar.enable_steady_tick(Duration::from_millis(120));
        bar
    }
}
