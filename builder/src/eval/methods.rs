//! The ranking methods compared: the paper's bit score, and the product's re-ranking with the
//! variations of its settings that were measured against it.

use kamae_core::db::Database;
use kamae_core::fit::{RerankOptions, search_and_rerank};
use kamae_core::query::{Query, QueryOptions, Sketch};
use kamae_core::search::SearchOptions;
use kamae_core::view::View;

/// How one method retrieves: search settings and optional re-ranking.
#[derive(Clone, Debug, PartialEq)]
pub struct Method {
    /// Row label.
    pub name: String,
    /// Near-tie tolerance.
    pub tolerance: f32,
    /// Re-ranking by view fit, or `None` for the bit score alone.
    pub rerank: Option<RerankOptions>,
}

/// One ranked result: pose and the view it is drawn from.
pub type Ranked = (u32, View);

/// Runs a method on one sketch, returning up to `k` results.
pub fn retrieve(db: &Database, sketch: &Sketch, method: &Method, k: usize) -> Vec<Ranked> {
    let query = Query::from_sketch(
        sketch,
        &QueryOptions {
            tolerance: method.tolerance,
        },
    );
    match &method.rerank {
        None => {
            let result = db.search(
                &query,
                &SearchOptions {
                    k,
                    histogram: false,
                    ..SearchOptions::default()
                },
            );
            result
                .hits
                .iter()
                .filter_map(|h| Some((h.pose, db.views().get(h.view as usize)?)))
                .collect()
        }
        Some(options) => {
            // The product's path (the app's and `query`'s), without the histogram.
            let options = RerankOptions { k, ..*options };
            let query_options = QueryOptions {
                tolerance: method.tolerance,
            };
            search_and_rerank(db, sketch, &query_options, &options, false)
                .1
                .iter()
                .map(|f| (f.hit.pose, f.fit.view))
                .collect()
        }
    }
}

/// The methods compared, first the paper's; the flag marks those run on the paper's database
/// (dedup at 80). `RerankOptions::default()` is the product's configuration.
pub fn methods() -> Vec<(Method, bool)> {
    let product = RerankOptions::default();
    // Fitting only, with no affine pool and no diversity: the earlier steps of the method.
    let bits_only = RerankOptions {
        screened: 100,
        candidates: 100,
        affine: 0,
        ..product
    };
    let plain = RerankOptions {
        min_pose_distance: 0.0,
        min_frame_gap: 0,
        ..bits_only
    };
    let screened = RerankOptions {
        screened: 2000,
        candidates: 100,
        ..bits_only
    };
    let method = |name: &str, tolerance: f32, rerank: Option<RerankOptions>| Method {
        name: name.into(),
        tolerance,
        rerank,
    };
    vec![
        (method("paper: dedup 80, bit score", 0.0, None), true),
        (method("all poses, bit score", 0.0, None), false),
        (method("all poses, fit 100", 0.0, Some(plain)), false),
        (
            method("all poses, fit 100, diverse", 0.0, Some(bits_only)),
            false,
        ),
        (
            method(
                "all poses, screen 2000, fit 100, diverse",
                0.0,
                Some(screened),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 5000, fit 200, diverse",
                0.0,
                Some(RerankOptions {
                    screened: 5000,
                    candidates: 200,
                    ..screened
                }),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 2000, fit 100, affine 100, diverse",
                0.0,
                Some(RerankOptions {
                    affine: 100,
                    ..screened
                }),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 50, fit 50, affine 100, diverse (default)",
                0.0,
                Some(product),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 20, fit 20, affine 100, diverse",
                0.0,
                Some(RerankOptions {
                    screened: 20,
                    candidates: 20,
                    ..product
                }),
            ),
            false,
        ),
        (
            method(
                "all poses, screen 100, fit 50, affine 150, diverse",
                0.0,
                Some(RerankOptions {
                    screened: 100,
                    affine: 150,
                    ..product
                }),
            ),
            false,
        ),
        (
            method("default, tolerance 0.05", 0.05, Some(product)),
            false,
        ),
        (
            method(
                "default, either side",
                0.0,
                Some(RerankOptions {
                    mirrored: true,
                    ..product
                }),
            ),
            false,
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::HIT_THRESHOLD;
    use crate::eval::metrics::{error_2d, error_3d, oracle_hit};
    use crate::eval::simulate::{Drawing, simulate_sketch};
    use glam::Vec3;
    use kamae_core::joints::JOINT_COUNT;
    use kamae_core::synthetic::SplitMix64;
    use kamae_core::synthetic::random_database;

    #[test]
    fn an_undisturbed_full_sketch_of_a_stored_pose_is_a_3d_and_2d_hit() {
        let db = random_database(300, 4);
        let pose = db
            .pose(42)
            .map(|p| *p.joints)
            .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
        let mut rng = SplitMix64::new(1);
        let view = View {
            azimuth_deg: 33.0,
            elevation_deg: 12.0,
            roll_deg: 4.0,
        };
        let sketch = simulate_sketch(
            &pose,
            &Drawing {
                view,
                jitter: 0.0,
                placed: 10,
            },
            &mut rng,
        );
        let method = Method {
            name: "rerank".into(),
            tolerance: 0.0,
            rerank: Some(RerankOptions {
                screened: 300,
                candidates: 300,
                ..RerankOptions::default()
            }),
        };
        let ranked = retrieve(&db, &sketch, &method, 10);
        let found = ranked.iter().any(|&(id, view)| {
            let joints = db
                .pose(id)
                .map(|p| *p.joints)
                .unwrap_or([Vec3::ZERO; JOINT_COUNT]);
            error_3d(&joints, &pose) < HIT_THRESHOLD
                && error_2d(&joints, &view, &sketch) < HIT_THRESHOLD
        });
        assert!(found, "{ranked:?}");
        assert!(oracle_hit(&db, &pose));
    }
}
