//! Retrieval on a synthetic 3D pose database built through the public API.

use kamae_core::synthetic::random_database;
use kamae_core::synthetic::traced_sketch;
use kamae_core::{QueryOptions, SearchOptions};

#[test]
fn every_pose_traced_from_each_of_its_views_ranks_first_among_the_top_ties() {
    let db = random_database(300, 11);
    let options = SearchOptions {
        k: db.pose_count(),
        ..SearchOptions::default()
    };
    for pose in 0..db.pose_count() as u32 {
        for (v, view) in db.views().views.iter().enumerate() {
            let sketch = traced_sketch(&db, pose, view, 10);
            let result = db.search_sketch(&sketch, &QueryOptions::default(), &options);
            assert_eq!(result.max_score, 90);
            let top = result.hits.first().map_or(0, |h| h.score);
            assert_eq!(
                top, 90,
                "pose {pose} view {v}: its own feature must score fully"
            );
            let tied: Vec<_> = result.hits.iter().take_while(|h| h.score == top).collect();
            let own = tied.iter().find(|h| h.pose == pose);
            let Some(own) = own else {
                panic!(
                    "pose {pose} view {v} is not among the {} poses tied at the top",
                    tied.len()
                );
            };
            // The pose's best view is its first full-score view, which is this one or an
            // earlier view with an identical feature.
            let own_feature = db.index().pose_features(pose as usize).start + v;
            assert!(own.feature as usize <= own_feature);
            assert_eq!(
                db.index().feature(own.feature as usize),
                db.index().feature(own_feature)
            );
        }
    }
}

#[test]
fn each_pose_appears_once_and_scores_never_rise_down_the_list() {
    let db = random_database(200, 5);
    let view = kamae_core::View::new(20.0, 10.0);
    let sketch = traced_sketch(&db, 17, &view, 10);
    let result = db.search_sketch(
        &sketch,
        &QueryOptions::default(),
        &SearchOptions {
            k: 150,
            ..Default::default()
        },
    );
    assert_eq!(result.hits.len(), 150);
    let mut seen = std::collections::HashSet::new();
    for pair in result.hits.windows(2) {
        assert!(
            pair[0].score > pair[1].score
                || (pair[0].score == pair[1].score && pair[0].feature < pair[1].feature)
        );
    }
    for hit in &result.hits {
        assert!(seen.insert(hit.pose), "pose {} appears twice", hit.pose);
    }
    assert_eq!(
        result.histogram.iter().sum::<u32>() as usize,
        db.feature_count()
    );
}

#[test]
fn partial_queries_score_only_placed_joints_and_rank_the_source_at_the_top() {
    let db = random_database(300, 23);
    let options = SearchOptions {
        k: db.pose_count(),
        ..SearchOptions::default()
    };
    for placed in [2usize, 4, 6, 8] {
        let pairs = placed * (placed - 1) / 2;
        for pose in (0..db.pose_count() as u32).step_by(37) {
            let view = db
                .views()
                .get((pose as usize * 7) % db.views().len())
                .expect("a view of the set");
            let sketch = traced_sketch(&db, pose, &view, placed);
            let result = db.search_sketch(&sketch, &QueryOptions::default(), &options);
            assert_eq!(result.max_score as usize, 2 * pairs, "{placed} joints");
            let top = result.hits[0].score;
            assert_eq!(top, result.max_score);
            assert!(
                result
                    .hits
                    .iter()
                    .take_while(|h| h.score == top)
                    .any(|h| h.pose == pose)
            );
            // Fewer joints constrain less: at least as many poses tie at the top as with all 10.
            let full = db.search_sketch(
                &traced_sketch(&db, pose, &view, 10),
                &QueryOptions::default(),
                &options,
            );
            let ties = |r: &kamae_core::SearchResult| {
                r.hits.iter().filter(|h| h.score == r.hits[0].score).count()
            };
            assert!(ties(&result) >= ties(&full));
        }
    }
}

#[test]
fn an_empty_or_single_joint_sketch_returns_no_results() {
    let db = random_database(20, 2);
    let view = kamae_core::View::new(0.0, 0.0);
    for placed in [0, 1] {
        let sketch = traced_sketch(&db, 3, &view, placed);
        let result = db.search_sketch(&sketch, &QueryOptions::default(), &SearchOptions::default());
        assert!(result.hits.is_empty());
    }
}
