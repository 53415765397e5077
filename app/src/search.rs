//! The search orchestration: which search runs when, and what is kept of the last one.
//!
//! [`run_search`] is a pure function of the database, the sketch and the search settings, so
//! it can move to a worker thread unchanged; today [`SearchState::refresh`] calls it on the UI
//! thread after every change of the sketch, the settings or the database (it takes
//! microseconds to about a millisecond).

use crate::persist::SearchSettings;
use crate::sketch::SketchModel;
use kamae_core::fit::{RerankOptions, search_and_rerank};
use kamae_core::search::{HISTOGRAM_BINS, SearchResult};
use kamae_core::{Database, QueryOptions, SearchOptions, Sketch, View};
use std::time::{Duration, Instant};

/// One search's results.
#[derive(Clone, Debug)]
pub struct SearchOutcome {
    /// The search; with re-ranking its `hits` are the re-ranked results, best first.
    pub result: SearchResult,
    /// The fitted view of each hit when re-ranked, aligned with `result.hits`.
    pub fitted_views: Vec<Option<View>>,
    /// For each hit, whether it matched the sketch with its sides swapped.
    pub mirrored: Vec<bool>,
    /// How long the search took.
    pub elapsed: Duration,
}

impl SearchOutcome {
    /// No results (before the first search).
    pub fn empty() -> SearchOutcome {
        SearchOutcome {
            result: SearchResult {
                hits: Vec::new(),
                histogram: [0; HISTOGRAM_BINS],
                max_score: 0,
                features_scanned: 0,
            },
            fitted_views: Vec::new(),
            mirrored: Vec::new(),
            elapsed: Duration::ZERO,
        }
    }
}

/// Searches `db` for `sketch` with `settings`: the paper's bit ranking, re-ranked by a fit of
/// the camera when `settings.rerank` is on.
pub fn run_search(db: &Database, sketch: &Sketch, settings: &SearchSettings) -> SearchOutcome {
    let started = Instant::now();
    let query_options = QueryOptions {
        tolerance: settings.tolerance,
    };
    let k = settings.result_count;
    let (mut result, fitted) = if settings.rerank {
        let options = RerankOptions {
            k,
            // Diversity drops near-duplicates, so fit more candidates than results wanted.
            candidates: RerankOptions::default().candidates.max(2 * k),
            mirrored: settings.mirrored,
            ..RerankOptions::default()
        };
        search_and_rerank(db, sketch, &query_options, &options, true)
    } else {
        let options = SearchOptions {
            k,
            ..SearchOptions::default()
        };
        (
            db.search_sketch(sketch, &query_options, &options),
            Vec::new(),
        )
    };
    // A sketch too degenerate to fit a camera to keeps the bit ranking.
    let (fitted_views, mirrored) = if fitted.is_empty() {
        result.hits.truncate(k);
        (
            vec![None; result.hits.len()],
            vec![false; result.hits.len()],
        )
    } else {
        result.hits = fitted.iter().map(|f| f.hit).collect();
        (
            fitted.iter().map(|f| Some(f.fit.view)).collect(),
            fitted.iter().map(|f| f.mirrored).collect(),
        )
    };
    SearchOutcome {
        result,
        fitted_views,
        mirrored,
        elapsed: started.elapsed(),
    }
}

/// What a search depends on: when none of it changed, the last results stand.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SearchKey {
    sketch_revision: u64,
    settings: SearchSettings,
    database_generation: u64,
}

/// What [`SearchState::refresh`] did.
#[must_use]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refresh {
    /// Nothing changed: the last results stand.
    Unchanged,
    /// A search ran; `sketch_changed` when the sketch is not the one searched before.
    Searched {
        /// The sketch changed since the last search (not only the settings or the database).
        sketch_changed: bool,
    },
}

/// The last search and what it was run on.
#[derive(Debug)]
pub struct SearchState {
    last: SearchOutcome,
    key: Option<SearchKey>,
    count: u64,
}

impl Default for SearchState {
    fn default() -> Self {
        SearchState::new()
    }
}

impl SearchState {
    /// No search run yet.
    pub fn new() -> SearchState {
        SearchState {
            last: SearchOutcome::empty(),
            key: None,
            count: 0,
        }
    }

    /// Runs the search if the sketch, the settings or the database (`database_generation`)
    /// changed since the last one.
    pub fn refresh(
        &mut self,
        db: &Database,
        model: &SketchModel,
        settings: &SearchSettings,
        database_generation: u64,
    ) -> Refresh {
        let key = SearchKey {
            sketch_revision: model.revision(),
            settings: *settings,
            database_generation,
        };
        if self.key == Some(key) {
            return Refresh::Unchanged;
        }
        let sketch_changed = self
            .key
            .is_some_and(|last| last.sketch_revision != key.sketch_revision);
        self.last = run_search(db, model.joints(), settings);
        self.key = Some(key);
        self.count += 1;
        Refresh::Searched { sketch_changed }
    }

    /// The last search's result.
    pub fn result(&self) -> &SearchResult {
        &self.last.result
    }

    /// The fitted view of each result when re-ranked (aligned with the result's hits).
    pub fn fitted_views(&self) -> &[Option<View>] {
        &self.last.fitted_views
    }

    /// How long the last search took.
    pub fn elapsed(&self) -> Duration {
        self.last.elapsed
    }

    /// Searches run since the start.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Where result `pose` stands among the results shown.
    pub fn position(&self, pose: u32) -> Option<usize> {
        self.last.result.hits.iter().position(|h| h.pose == pose)
    }

    /// The fitted view of result `pose`, when re-ranked.
    pub fn fitted_view(&self, pose: u32) -> Option<View> {
        let at = self.position(pose)?;
        self.last.fitted_views.get(at).copied().flatten()
    }

    /// Whether result `pose` matched the sketch with its sides swapped.
    pub fn is_mirrored(&self, pose: u32) -> bool {
        self.position(pose)
            .and_then(|at| self.last.mirrored.get(at).copied())
            .unwrap_or(false)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use glam::Vec2;

    #[test]
    fn a_search_runs_once_per_change() {
        let db = kamae_core::synthetic::random_database(40, 2);
        let mut model = SketchModel::new();
        let settings = SearchSettings::default();
        let mut search = SearchState::new();
        assert!(search.result().hits.is_empty());
        assert_eq!(
            search.refresh(&db, &model, &settings, 0),
            Refresh::Searched {
                sketch_changed: false
            }
        );
        assert_eq!(
            search.refresh(&db, &model, &settings, 0),
            Refresh::Unchanged
        );
        model.place_next(Vec2::new(0.0, -100.0));
        model.place_next(Vec2::new(0.0, 40.0));
        assert_eq!(
            search.refresh(&db, &model, &settings, 0),
            Refresh::Searched {
                sketch_changed: true
            }
        );
        assert!(!search.result().hits.is_empty());
        assert_eq!(search.fitted_views().len(), search.result().hits.len());
        assert_eq!(
            search.refresh(&db, &model, &settings, 1),
            Refresh::Searched {
                sketch_changed: false
            }
        );
        assert_eq!(search.count(), 3);
    }
}
