//! The ranking methods compared: the paper's bit score, and the product's re-ranking with the
//! variations of its settings that were measured against it.

use glam::Vec3;
use kamae_core::db::Database;
use kamae_core::fit::{RerankOptions, search_and_rerank};
use kamae_core::joints::JOINT_COUNT;
use kamae_core::query::{Query, QueryOptions, Sketch};
use kamae_core::refine::{RefineOptions, Refinement, refine_hit};
use kamae_core::search::SearchOptions;
use kamae_core::skeleton::Skeleton;
use kamae_core::view::View;

/// How many of a query's first results the refinement bends (all of the report's Hit@20).
pub const REFINED_RESULTS: usize = 20;

/// How one method retrieves: search settings and optional re-ranking.
#[derive(Clone, Debug, PartialEq)]
pub struct Method {
    /// Row label.
    pub name: String,
    /// Near-tie tolerance.
    pub tolerance: f32,
    /// Re-ranking by view fit, or `None` for the bit score alone.
    pub rerank: Option<RerankOptions>,
    /// Refinement of the first [`REFINED_RESULTS`] results, or `None` to keep them as captured.
    /// Needs `rerank` (the refinement starts from the fitted view).
    pub refine: Option<RefineOptions>,
}

/// One ranked result: the pose, the view it is drawn from, and its joints (refined, or as
/// stored), in the database's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Ranked {
    /// Pose index.
    pub pose: u32,
    /// The view it is drawn from.
    pub view: View,
    /// Its ten joints, metres, pelvis at the origin.
    pub joints: [Vec3; JOINT_COUNT],
    /// The refinement's outcome, when the method refines: whether it was refined, the largest
    /// change of a bone (degrees), and every solved bone inside its range.
    pub refined: Option<RefinedStats>,
}

/// What the refinement did to one result.
#[derive(Clone, Debug, PartialEq)]
pub struct RefinedStats {
    /// Whether it was refined (not left as captured for a reason).
    pub refined: bool,
    /// The change of every solved bone (the root's orientation excluded), degrees.
    pub bone_changes_deg: Vec<f32>,
    /// Solved bones whose refined values lie inside the database's ranges, checked here
    /// against [`Database::ranges`] (not taken from the solver's word).
    pub bones_in_range: usize,
    /// Whether every bone of the ten joints' paths of the captured pose lies inside its ASF
    /// `limits` box, for comparison.
    pub captured_inside_asf_limits: bool,
    /// Time of this result's refinement, microseconds.
    pub micros: f64,
}

/// The statistics of one refined result: `refinement` of pose `id` of `db`.
fn refined_stats(db: &Database, id: u32, refinement: &Refinement, micros: f64) -> RefinedStats {
    let mut stats = RefinedStats {
        refined: refinement.not_refined.is_none(),
        bone_changes_deg: Vec::new(),
        bones_in_range: 0,
        captured_inside_asf_limits: true,
        micros,
    };
    let (Some(skeleton), Some(captured)) = (db.skeleton_of(id), db.channels(id)) else {
        return stats;
    };
    let starts = skeleton.bone_channel_starts();
    let ranges = db.ranges().of_skeleton(skeleton);
    let values = |channels: &[f32], b: usize| {
        let span = starts[b]..starts[b] + skeleton.bones[b].dofs.len();
        channels.get(span).map(<[f32]>::to_vec).unwrap_or_default()
    };
    for change in &refinement.pose.changes {
        let Some(b) = change.bone.map(usize::from) else {
            continue;
        };
        stats.bone_changes_deg.push(change.change_deg);
        let inside = match ranges.get(b).copied().flatten() {
            Some(range) => range.allows(&skeleton.bones[b], &values(&refinement.pose.channels, b)),
            None => true,
        };
        stats.bones_in_range += usize::from(inside);
    }
    stats.captured_inside_asf_limits = on_joint_paths(skeleton).into_iter().all(|b| {
        let bone = &skeleton.bones[b];
        bone.limits.len() != bone.dofs.len()
            || values(&captured, b)
                .iter()
                .zip(&bone.limits)
                .all(|(v, [lo, hi])| (*lo..=*hi).contains(&wrapped(*v)))
    });
    stats
}

/// An angle wrapped to ±π, as the ASF limits are written.
fn wrapped(radians: f32) -> f32 {
    (radians + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
}

/// The bones on a path from the root to one of the ten joint sites.
fn on_joint_paths(skeleton: &Skeleton) -> Vec<usize> {
    let paths: Vec<Vec<bool>> = (0..JOINT_COUNT).map(|j| skeleton.joint_path(j)).collect();
    (0..skeleton.bones.len())
        .filter(|&b| paths.iter().any(|path| path[b]))
        .collect()
}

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
                .filter_map(|h| {
                    Some(Ranked {
                        pose: h.pose,
                        view: db.views().get(h.view as usize)?,
                        joints: *db.pose(h.pose)?.joints,
                        refined: None,
                    })
                })
                .collect()
        }
        Some(options) => {
            // The product's path (the app's and `query`'s), without the histogram.
            let options = RerankOptions { k, ..*options };
            let query_options = QueryOptions {
                tolerance: method.tolerance,
            };
            let fitted = search_and_rerank(db, sketch, &query_options, &options, false).1;
            fitted
                .iter()
                .enumerate()
                .filter_map(|(rank, f)| {
                    let stored = *db.pose(f.hit.pose)?.joints;
                    let refine = method.refine.filter(|_| rank < REFINED_RESULTS);
                    let (joints, refined) = match refine {
                        None => (stored, None),
                        Some(refine_options) => {
                            let start = std::time::Instant::now();
                            let r = refine_hit(db, f, sketch, &refine_options)?;
                            let micros = start.elapsed().as_secs_f64() * 1e6;
                            let stats = refined_stats(db, f.hit.pose, &r, micros);
                            (r.pose.joints, Some(stats))
                        }
                    };
                    Some(Ranked {
                        pose: f.hit.pose,
                        view: f.fit.view,
                        joints,
                        refined,
                    })
                })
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
        refine: None,
    };
    let refined = |name: &str, refine: RefineOptions| Method {
        name: name.into(),
        tolerance: 0.0,
        rerank: Some(product),
        refine: Some(refine),
    };
    let shipped = RefineOptions::default();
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
        (
            refined(
                &format!(
                    "default, refined (pull {}, change {}°, depth {}, direction {}, iterations {}) \
                     (default)",
                    shipped.pull_weight,
                    shipped.max_change_deg,
                    shipped.depth_weight,
                    shipped.direction_weight,
                    shipped.max_iterations
                ),
                shipped,
            ),
            false,
        ),
    ]
}

/// The refinement's sweep (`eval --refine-sweep`): one setting at a time moved away from the
/// shipped [`RefineOptions::default`], to choose each by the numbers.
pub fn refine_sweep() -> Vec<(Method, bool)> {
    let shipped = RefineOptions::default();
    let mut variants = Vec::new();
    for pull_weight in [0.002f32, 0.005, 0.01, 0.05, 0.1] {
        variants.push(RefineOptions {
            pull_weight,
            ..shipped
        });
    }
    for max_change_deg in [10.0f32, 20.0, 90.0] {
        variants.push(RefineOptions {
            max_change_deg,
            ..shipped
        });
    }
    for depth_weight in [0.0f32, 0.3, 2.0, 4.0] {
        variants.push(RefineOptions {
            depth_weight,
            ..shipped
        });
    }
    for direction_weight in [0.0f32, 0.3, 3.0] {
        variants.push(RefineOptions {
            direction_weight,
            ..shipped
        });
    }
    for max_iterations in [2u32, 4, 8] {
        variants.push(RefineOptions {
            max_iterations,
            ..shipped
        });
    }
    variants
        .into_iter()
        .map(|refine| {
            let name = format!(
                "refined, sweep (pull {}, change {}°, depth {}, direction {}, iterations {})",
                refine.pull_weight,
                refine.max_change_deg,
                refine.depth_weight,
                refine.direction_weight,
                refine.max_iterations
            );
            (
                Method {
                    name,
                    tolerance: 0.0,
                    rerank: Some(RerankOptions::default()),
                    refine: Some(refine),
                },
                false,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::metrics::{error_2d, error_3d, oracle_hit};
    use crate::eval::simulate::{Drawing, simulate_sketch};
    use crate::eval::{BONE_CHANGE, HIT_THRESHOLD};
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
                bone_change: BONE_CHANGE,
            },
            &mut rng,
        );
        let method = Method {
            name: "rerank".into(),
            tolerance: 0.0,
            refine: None,
            rerank: Some(RerankOptions {
                screened: 300,
                candidates: 300,
                ..RerankOptions::default()
            }),
        };
        let ranked = retrieve(&db, &sketch, &method, 10);
        let found = ranked.iter().any(|r| {
            error_3d(&r.joints, &pose) < HIT_THRESHOLD
                && error_2d(&r.joints, &r.view, &sketch) < HIT_THRESHOLD
        });
        assert!(found, "{ranked:?}");
        assert!(oracle_hit(&db, &pose));
    }
}
