//! `kamae-builder query`: the JSON lines protocol for scripts.
//!
//! Each line of the input is one query:
//! ```json
//! {"joints": {"neck": [x, y], "pelvis": [x, y], ...}, "k": 20, "tolerance": 0.05}
//! ```
//! with screen coordinates (x right, y down, any unit), any subset of the ten joints (by their
//! names, [`Joint::name`]; a joint given as `null` is not placed), and the optional settings `k`
//! (results wanted, default [`DEFAULT_K`], at most [`MAX_K`]), `tolerance` (the near-tie
//! tolerance as a fraction of the sketch's scale, default 0: the paper's method) and `rerank`
//! (default `true`: results are re-ranked by a continuous fit of the camera, ordered by
//! `rank_error`, and each `view` is the fitted one; `false` gives the paper's bit ranking at the
//! stored views), and `mirrored` (default `false`; `true` also matches the sketch with its sides
//! swapped, for drawings whose left and right are unsure, and marks such results with
//! `"mirrored": true`), and `refine` (default `false`; `true` bends every result into the drawn
//! pose, [`kamae_core::refine`], and adds its `"refined"` object; needs `rerank`). Each query
//! gets one line back:
//! ```json
//! {"results": [{"pose": 12, "score": 88, "fit_error": 0.031, "rank_error": 0.018,
//!               "source": {"subject": "01", "trial": "01", "frame": 121, "description": "..."},
//!               "view": {"azimuth": 45.0, "elevation": 30.0, "roll": 0.0},
//!               "joints2d": {"pelvis": [x, y], ...},
//!               "facing_deg": -31.5, "joints3d": {"pelvis": [0.0, 0.0, 0.0], ...},
//!               "refined": {"channels": {"root": [...], "lowerback": [...], ...},
//!                           "facing_deg": -31.5, "joints3d": {...}, "joints2d": {...},
//!                           "fit_error": 0.012, "max_change_deg": 14.2,
//!                           "mean_change_deg": 3.1}}, ...],
//!  "micros": 1234}
//! ```
//! Results are in ranking order; `score` is the number of agreeing bits; `fit_error` is the mean
//! distance from the sketch to the result at its fitted view and `rank_error` the same once each
//! drawn bone may have its own length (drawings get proportions wrong: see
//! `RerankOptions::bone_length_prior`), both in units of the sketch's torso; the view's angles are
//! degrees by the core's convention ([`kamae_core::view`]); `joints2d` is the result's ten
//! joints projected from its view and laid over the sketch by the best similarity transform
//! ([`overlay_on_sketch`]), in the sketch's coordinates; `micros` is the time of the search
//! itself (and of the refinement, when asked).
//!
//! `facing_deg` is the turn about y that the database removed to make the figure face +z, and
//! `joints3d` = `R_y(−facing) · (FK(channels) − pelvis)` in metres, at these sites: pelvis = the
//! root; neck = the end of `thorax`; elbows, wrists, knees and ankles = the ends of
//! `l/rhumerus`, `l/rradius`, `l/rfemur` and `l/rtibia`. A refined pose's `channels` give, for
//! `root` and every bone with degrees of freedom, the values in the ASF's `dof` order, rotations
//! in degrees (whatever the ASF's angle unit) and translations in metres; its `joints3d` are in
//! the captured pose's frame (the same `facing_deg`, the same pelvis). The forward kinematics
//! (FK) is Acclaim's: a bone's `axis` angles give `C` (rotations about fixed axes, the first
//! listed applied first), its `dof` values give `M` the same way, its global rotation is
//! `parent · C · M · C⁻¹`, and its end is its start plus `global · direction · length`; the
//! root's global rotation is `C_root · M_root · C_root⁻¹` and its position the `:root` position
//! plus its translation channels, lengths in the ASF's `:units length` converted to metres
//! (CMU's `0.45` means 1 unit = 1/0.45 inches). A line that is not a valid query gets `{"error": "line N: ..."}` and the stream goes
//! on. Blank lines are ignored. Every answer is flushed at once, so a script may write a query
//! and wait for its answer.

use glam::Vec2;
use kamae_core::align::Similarity;
use kamae_core::align::overlay_on_sketch;
use kamae_core::fit::{RerankOptions, search_and_rerank};
use kamae_core::refine::{RefineOptions, Refinement, refine_hits};
use kamae_core::search::Threads;
use kamae_core::skeleton::{Dof, Skeleton, normalised_joints};
use kamae_core::{Database, JOINT_COUNT, Joint, QueryOptions, SearchOptions, Sketch, View};
use serde::Serialize;
use serde::ser::SerializeMap;
use serde_json::Value;
use std::io::{BufRead, Write};
use std::time::Instant;

/// Results returned when a query does not say `k`.
pub const DEFAULT_K: usize = 20;
/// Most results one query may ask for.
pub const MAX_K: usize = 10_000;
/// Longest accepted input line, bytes.
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// Where a result comes from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Source {
    /// Subject id.
    pub subject: String,
    /// Trial id.
    pub trial: String,
    /// AMC frame number.
    pub frame: u32,
    /// The trial's description (empty when the index had none).
    pub description: String,
}

impl Source {
    /// The source of pose `id`.
    pub fn of(db: &Database, id: u32) -> Option<Source> {
        let pose = db.pose(id)?;
        Some(Source {
            subject: pose.trial.subject.clone(),
            trial: pose.trial.trial.clone(),
            frame: pose.frame,
            description: pose.trial.description.clone(),
        })
    }
}

/// A view in the protocol: degrees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ViewJson {
    /// Azimuth, degrees.
    pub azimuth: f32,
    /// Elevation, degrees.
    pub elevation: f32,
    /// Roll, degrees.
    pub roll: f32,
}

/// Joints by name in joint index order, serialised as a JSON object.
#[derive(Clone, Debug, PartialEq)]
pub struct JointMap<T>(pub [T; JOINT_COUNT]);

impl<T: Serialize> Serialize for JointMap<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(JOINT_COUNT))?;
        for (j, v) in Joint::ALL.iter().zip(&self.0) {
            map.serialize_entry(j.name(), v)?;
        }
        map.end()
    }
}

/// One result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ResultJson {
    /// Pose id.
    pub pose: u32,
    /// Agreeing bits.
    pub score: u32,
    /// With re-ranking: mean distance between the sketch and the result at its fitted view, in
    /// units of the sketch's torso.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit_error: Option<f32>,
    /// With re-ranking: the error results are ordered by, `fit_error` once each drawn stick
    /// bone's length is refitted ([`kamae_core::fit::RerankOptions::bone_length_prior`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rank_error: Option<f32>,
    /// Where it comes from.
    pub source: Source,
    /// The view it matched from.
    pub view: ViewJson,
    /// Its ten joints from that view, laid over the sketch.
    pub joints2d: JointMap<[f32; 2]>,
    /// The turn about y that the database removed from the pose, degrees.
    pub facing_deg: f32,
    /// Its ten joints in 3D: `R_y(−facing) · (FK(channels) − pelvis)`, metres.
    pub joints3d: JointMap<[f32; 3]>,
    /// With `"mirrored": true` in the query: `true` when the result matched the sketch with its
    /// sides swapped (its left joints lie on the sketch's right ones, as `joints2d` shows).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
    /// With `"refine": true` in the query: the pose refined into the drawn one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined: Option<RefinedJson>,
}

/// A refined result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RefinedJson {
    /// Its channel values by bone ([`ChannelMap`]).
    pub channels: ChannelMap,
    /// The facing turn the database removed, degrees (the captured pose's: a refined pose is
    /// never turned again).
    pub facing_deg: f32,
    /// Its ten joints in 3D, in the captured pose's frame, metres.
    pub joints3d: JointMap<[f32; 3]>,
    /// Its ten joints from the result's view, laid over the sketch.
    pub joints2d: JointMap<[f32; 2]>,
    /// Mean distance to the sketch, in units of the sketch's torso.
    pub fit_error: f32,
    /// The largest change of a bone from the captured pose, degrees.
    pub max_change_deg: f32,
    /// The mean change of the solved bones, degrees.
    pub mean_change_deg: f32,
    /// Why the pose was left as captured, when it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub not_refined: Option<String>,
}

/// Channel values by bone name: `root` first, then every bone with degrees of freedom, each in
/// its ASF `dof` order; rotations in degrees, translations in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelMap(pub Vec<(String, Vec<f32>)>);

impl ChannelMap {
    /// The channels of a pose of `skeleton`.
    pub fn of(skeleton: &Skeleton, channels: &[f32]) -> ChannelMap {
        let unit = |dof: Dof, v: f32| if dof.is_rotation() { v.to_degrees() } else { v };
        let mut values = skeleton.channels().zip(channels.iter().copied());
        let mut take = |dofs: &[Dof]| -> Vec<f32> {
            dofs.iter()
                .filter_map(|_| values.next().map(|(d, v)| unit(d, v)))
                .collect()
        };
        let mut map = vec![("root".to_owned(), take(&skeleton.root.order))];
        for bone in &skeleton.bones {
            if !bone.dofs.is_empty() {
                map.push((bone.name.clone(), take(&bone.dofs)));
            }
        }
        ChannelMap(map)
    }
}

impl Serialize for ChannelMap {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (name, values) in &self.0 {
            map.serialize_entry(name, values)?;
        }
        map.end()
    }
}

/// The answer to one query.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Answer {
    /// Results, best first.
    pub results: Vec<ResultJson>,
    /// Search time, microseconds.
    pub micros: u64,
}

/// A parsed query.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    /// The placed joints.
    pub sketch: Sketch,
    /// Results wanted.
    pub k: usize,
    /// Near-tie tolerance.
    pub tolerance: f32,
    /// Re-rank by the continuous view fit (the default); `false` gives the paper's bit ranking.
    pub rerank: bool,
    /// Also match the sketch with its sides swapped ([`RerankOptions::mirrored`]; needs
    /// `rerank`).
    pub mirrored: bool,
    /// Refine every result into the drawn pose ([`kamae_core::refine`]; needs `rerank`).
    pub refine: bool,
}

/// Largest magnitude of a sketch coordinate. Beyond it the similarity fit that lays results
/// over the sketch overflows `f32` (it multiplies coordinates), and an answer would carry
/// `null`s where its numbers should be.
pub const MAX_COORDINATE: f64 = 1e30;

fn finite_number(v: &Value) -> Option<f32> {
    let x = v.as_f64()?;
    let x = x as f32;
    x.is_finite().then_some(x)
}

fn coordinate(v: &Value) -> Option<f32> {
    v.as_f64()
        .filter(|x| x.abs() <= MAX_COORDINATE)
        .and_then(|_| finite_number(v))
}

/// Parses one query line.
pub fn parse_request(line: &str) -> Result<Request, String> {
    let value: Value = serde_json::from_str(line).map_err(|e| format!("not valid JSON: {e}"))?;
    let Value::Object(object) = value else {
        return Err("expected a JSON object like {\"joints\": {\"neck\": [x, y], ...}}".into());
    };
    let mut request = Request {
        sketch: [None; JOINT_COUNT],
        k: DEFAULT_K,
        tolerance: 0.0,
        rerank: true,
        mirrored: false,
        refine: false,
    };
    let mut joints_given = false;
    for (key, value) in &object {
        match key.as_str() {
            "joints" => {
                joints_given = true;
                let Value::Object(joints) = value else {
                    return Err("`joints` must be an object of joint names to [x, y]".into());
                };
                for (name, point) in joints {
                    let joint = Joint::from_name(name).ok_or_else(|| {
                        format!(
                            "unknown joint `{name}` (expected one of {})",
                            Joint::ALL.map(Joint::name).join(", ")
                        )
                    })?;
                    let placed = match point {
                        Value::Null => None,
                        Value::Array(xy) if xy.len() == 2 => {
                            match (coordinate(&xy[0]), coordinate(&xy[1])) {
                                (Some(x), Some(y)) => Some(Vec2::new(x, y)),
                                _ => {
                                    return Err(format!(
                                        "joint `{name}`: expected [x, y] with two finite numbers of at most {MAX_COORDINATE:e} in magnitude, found {point}"
                                    ));
                                }
                            }
                        }
                        other => {
                            return Err(format!(
                                "joint `{name}`: expected [x, y] with two finite numbers, found {other}"
                            ));
                        }
                    };
                    request.sketch[joint.index()] = placed;
                }
            }
            "k" => {
                request.k = value
                    .as_u64()
                    .and_then(|k| usize::try_from(k).ok())
                    .filter(|&k| k <= MAX_K)
                    .ok_or_else(|| {
                        format!("`k` must be a whole number from 0 to {MAX_K}, found {value}")
                    })?;
            }
            "tolerance" => {
                request.tolerance =
                    finite_number(value).filter(|&t| t >= 0.0).ok_or_else(|| {
                        format!("`tolerance` must be a finite number of at least 0, found {value}")
                    })?;
            }
            "rerank" => {
                request.rerank = value
                    .as_bool()
                    .ok_or_else(|| format!("`rerank` must be true or false, found {value}"))?;
            }
            "mirrored" => {
                request.mirrored = value
                    .as_bool()
                    .ok_or_else(|| format!("`mirrored` must be true or false, found {value}"))?;
            }
            "refine" => {
                request.refine = value
                    .as_bool()
                    .ok_or_else(|| format!("`refine` must be true or false, found {value}"))?;
            }
            other => {
                return Err(format!(
                    "unknown field `{other}` (expected `joints`, `k`, `tolerance`, `rerank`, \
                     `mirrored` or `refine`)"
                ));
            }
        }
    }
    if !joints_given {
        return Err("missing `joints`: an object of joint names to [x, y]".into());
    }
    if request.mirrored && !request.rerank {
        return Err("`mirrored` needs the re-ranking (`\"rerank\": false` was given)".into());
    }
    if request.refine && !request.rerank {
        return Err("`refine` needs the re-ranking (`\"rerank\": false` was given)".into());
    }
    Ok(request)
}

/// One ranked result before it becomes JSON.
struct Ranked {
    pose: u32,
    score: u32,
    fit_error: Option<f32>,
    rank_error: Option<f32>,
    view: View,
    /// The overlay of the view's projection onto the sketch (when fitted).
    overlay: Option<Similarity>,
    mirrored: bool,
    refinement: Option<Refinement>,
}

/// Answers a parsed query.
pub fn answer(db: &Database, request: &Request) -> Answer {
    let query_options = QueryOptions {
        tolerance: request.tolerance,
    };
    let started = Instant::now();
    let views = db.views();
    let fitted = if request.rerank {
        let options = RerankOptions {
            k: request.k,
            mirrored: request.mirrored,
            ..RerankOptions::default()
        };
        search_and_rerank(db, &request.sketch, &query_options, &options, false).1
    } else {
        Vec::new()
    };
    let mut refinements = if request.refine {
        refine_hits(
            db,
            &fitted,
            &request.sketch,
            &RefineOptions::default(),
            fitted.len(),
        )
    } else {
        Vec::new()
    };
    refinements.resize(fitted.len(), None);
    // A sketch too degenerate to fit a camera to (all joints at one point) keeps the bit ranking.
    let ranked: Vec<Ranked> = if !fitted.is_empty() {
        fitted
            .iter()
            .zip(refinements)
            .map(|(f, refinement)| Ranked {
                pose: f.hit.pose,
                score: f.hit.score,
                fit_error: Some(f.fit.error),
                rank_error: Some(f.rank_error),
                view: f.fit.view,
                overlay: Some(f.fit.overlay),
                mirrored: f.mirrored,
                refinement,
            })
            .collect()
    } else {
        let options = SearchOptions {
            k: request.k,
            threads: Threads::Auto,
            histogram: false,
            exhaustive: false,
        };
        let result = db.search_sketch(&request.sketch, &query_options, &options);
        result
            .hits
            .iter()
            .filter_map(|h| {
                Some(Ranked {
                    pose: h.pose,
                    score: h.score,
                    fit_error: None,
                    rank_error: None,
                    view: views.get(h.view as usize)?,
                    overlay: None,
                    mirrored: false,
                    refinement: None,
                })
            })
            .collect()
    };
    let micros = u64::try_from(started.elapsed().as_micros()).unwrap_or(u64::MAX);
    let results = ranked
        .iter()
        .filter_map(|r| result_json(db, request, r))
        .collect();
    Answer { results, micros }
}

/// The JSON of one result.
fn result_json(db: &Database, request: &Request, r: &Ranked) -> Option<ResultJson> {
    let pose = db.pose(r.pose)?;
    let skeleton = db.skeleton_of(r.pose)?;
    let channels = db.channels(r.pose)?;
    let camera = r.view.camera();
    let projected: [Vec2; JOINT_COUNT] = std::array::from_fn(|j| camera.project(pose.joints[j]));
    let laid = match r.overlay {
        Some(similarity) => projected.map(|p| similarity.apply(p)),
        None => overlay_on_sketch(&projected, &request.sketch).0,
    };
    let joints3d = normalised_joints(skeleton, &skeleton.pose(&channels), pose.yaw);
    let facing_deg = pose.yaw.to_degrees();
    let refined = r.refinement.as_ref().map(|refinement| {
        let refined = &refinement.pose;
        let on_sketch = refined
            .joints
            .map(|j| refined.overlay.apply(camera.project(j)));
        RefinedJson {
            channels: ChannelMap::of(skeleton, &refined.channels),
            facing_deg,
            joints3d: JointMap(refined.joints.map(|j| j.to_array())),
            joints2d: JointMap(on_sketch.map(|p| [p.x, p.y])),
            fit_error: refined.fit_error,
            max_change_deg: refined.max_change_deg,
            mean_change_deg: refined.mean_change_deg,
            not_refined: refinement.not_refined.map(|reason| reason.to_string()),
        }
    });
    Some(ResultJson {
        pose: r.pose,
        score: r.score,
        fit_error: r.fit_error,
        rank_error: r.rank_error,
        source: Source::of(db, r.pose)?,
        view: ViewJson {
            azimuth: r.view.azimuth_deg,
            elevation: r.view.elevation_deg,
            roll: r.view.roll_deg,
        },
        joints2d: JointMap(laid.map(|p| [p.x, p.y])),
        facing_deg,
        joints3d: JointMap(joints3d.map(|j| j.to_array())),
        mirrored: r.mirrored,
        refined,
    })
}

/// The answer line (without the newline) for one input line, or `None` for a blank line.
/// `line_number` is 1-based and names the line in errors.
pub fn answer_line(db: &Database, line: &str, line_number: usize) -> Option<String> {
    if line.trim().is_empty() {
        return None;
    }
    let out = match parse_request(line) {
        Ok(request) => serde_json::to_string(&answer(db, &request)),
        Err(message) => error_line(line_number, &message),
    };
    Some(out.unwrap_or_else(|e| format!("{{\"error\": \"cannot encode the answer: {e}\"}}")))
}

fn error_line(line_number: usize, message: &str) -> serde_json::Result<String> {
    #[derive(Serialize)]
    struct ErrorJson {
        error: String,
    }
    serde_json::to_string(&ErrorJson {
        error: format!("line {line_number}: {message}"),
    })
}

/// What [`serve`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ServeStats {
    /// Queries answered with results.
    pub answered: usize,
    /// Lines answered with an error.
    pub errors: usize,
}

/// Reads one line of at most [`MAX_LINE_BYTES`] into `buf` (without the newline). Returns
/// `Ok(None)` at the end of the input and `Ok(Some(false))` for a line that was too long (and
/// has been skipped).
fn read_bounded_line(input: &mut impl BufRead, buf: &mut Vec<u8>) -> std::io::Result<Option<bool>> {
    buf.clear();
    let mut too_long = false;
    let mut any = false;
    loop {
        let available = match input.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if available.is_empty() {
            return Ok(if any { Some(!too_long) } else { None });
        }
        any = true;
        let (chunk, done) = match available.iter().position(|&b| b == b'\n') {
            Some(i) => (&available[..i], Some(i + 1)),
            None => (available, None),
        };
        if !too_long {
            if buf.len() + chunk.len() > MAX_LINE_BYTES {
                too_long = true;
                buf.clear();
            } else {
                buf.extend_from_slice(chunk);
            }
        }
        let used = done.unwrap_or(available.len());
        input.consume(used);
        if done.is_some() {
            return Ok(Some(!too_long));
        }
    }
}

/// Answers every line of `input` on `output`, one line each, flushing after each.
pub fn serve(
    db: &Database,
    mut input: impl BufRead,
    mut output: impl Write,
) -> std::io::Result<ServeStats> {
    let mut stats = ServeStats::default();
    let mut buf = Vec::new();
    let mut line_number = 0;
    while let Some(fits) = read_bounded_line(&mut input, &mut buf)? {
        line_number += 1;
        let reply = if !fits {
            Some(error_line(
                line_number,
                &format!("longer than {MAX_LINE_BYTES} bytes"),
            ))
        } else {
            match std::str::from_utf8(&buf) {
                Err(e) => Some(error_line(line_number, &format!("not UTF-8 text: {e}"))),
                Ok(line) => {
                    let line = line.strip_suffix('\r').unwrap_or(line);
                    answer_line(db, line, line_number).map(Ok)
                }
            }
        };
        let Some(reply) = reply else {
            continue;
        };
        let reply = reply.unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        if reply.starts_with("{\"error\"") {
            stats.errors += 1;
        } else {
            stats.answered += 1;
        }
        output.write_all(reply.as_bytes())?;
        output.write_all(b"\n")?;
        output.flush()?;
    }
    Ok(stats)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use kamae_core::synthetic;

    fn sketch_json(db: &Database, pose: u32, view: usize, scale: f32) -> String {
        let joints = db.pose(pose).unwrap().joints;
        let camera = db.views().get(view).unwrap().camera();
        let parts: Vec<String> = Joint::ALL
            .iter()
            .map(|j| {
                let p = camera.project(joints[j.index()]) * scale + Vec2::new(300.0, 200.0);
                format!("\"{}\": [{}, {}]", j.name(), p.x, p.y)
            })
            .collect();
        format!("{{\"joints\": {{{}}}, \"k\": 5}}", parts.join(", "))
    }

    #[test]
    fn mirrored_matching_finds_a_pose_labelled_the_wrong_way_round() {
        let db = synthetic::random_database(60, 5);
        // The drawing of pose 23 with every left joint named right and the other way round.
        let line = sketch_json(&db, 23, 5, 250.0)
            .replace("right_", "tmp_")
            .replace("left_", "right_")
            .replace("tmp_", "left_");
        let as_drawn: Value = serde_json::from_str(&answer_line(&db, &line, 1).unwrap()).unwrap();
        let first = &as_drawn["results"][0];
        assert!(first.get("mirrored").is_none(), "{first}");
        assert!(first["pose"] != 23 || first["fit_error"].as_f64().unwrap() > 0.01);
        let mirrored_line = line.replace("\"k\": 5", "\"k\": 5, \"mirrored\": true");
        let mirrored: Value =
            serde_json::from_str(&answer_line(&db, &mirrored_line, 1).unwrap()).unwrap();
        let first = &mirrored["results"][0];
        assert_eq!(first["pose"], 23, "{first}");
        assert_eq!(first["mirrored"], true);
        assert!(first["fit_error"].as_f64().unwrap() < 0.01, "{first}");
        // The pose's left wrist lies where the drawing's "right_wrist" is.
        let drawn: Value = serde_json::from_str(&line).unwrap();
        let (laid, at) = (
            &first["joints2d"]["left_wrist"],
            &drawn["joints"]["right_wrist"],
        );
        for c in 0..2 {
            let d = laid[c].as_f64().unwrap() - at[c].as_f64().unwrap();
            assert!(d.abs() < 3.0, "{laid} vs {at}");
        }
        let refused = answer_line(
            &db,
            &mirrored_line.replace("\"k\": 5", "\"k\": 5, \"rerank\": false"),
            4,
        )
        .unwrap();
        assert!(
            refused.contains("line 4") && refused.contains("`mirrored` needs"),
            "{refused}"
        );
    }

    #[test]
    fn refine_adds_the_refined_pose_and_every_result_has_its_3d_joints() {
        let db = synthetic::random_database(60, 5);
        let line = sketch_json(&db, 17, 9, 250.0);
        let plain: Value = serde_json::from_str(&answer_line(&db, &line, 1).unwrap()).unwrap();
        let refined_line = line.replace("\"k\": 5", "\"k\": 5, \"refine\": true");
        let refined_text = answer_line(&db, &refined_line, 1).unwrap();
        // Channels by bone, the root first (a parsed `Value` sorts its keys, so the text).
        assert!(
            refined_text.contains("\"channels\":{\"root\":["),
            "{refined_text}"
        );
        let refined: Value = serde_json::from_str(&refined_text).unwrap();
        let (plain, refined) = (
            plain["results"].as_array().unwrap(),
            refined["results"].as_array().unwrap(),
        );
        assert_eq!(plain.len(), refined.len());
        for (p, r) in plain.iter().zip(refined) {
            // Off by default; every result has its 3D joints and facing either way.
            assert!(p.get("refined").is_none(), "{p}");
            assert_eq!(p["joints3d"], r["joints3d"]);
            assert!(p["facing_deg"].is_number());
            let pelvis = &p["joints3d"]["pelvis"];
            assert_eq!(pelvis, &serde_json::json!([0.0, 0.0, 0.0]), "{p}");
            let refined = &r["refined"];
            for key in [
                "channels",
                "facing_deg",
                "joints3d",
                "joints2d",
                "fit_error",
            ] {
                assert!(refined.get(key).is_some(), "{key} missing in {refined}");
            }
            assert_eq!(refined["facing_deg"], p["facing_deg"]);
            // The refined pose fits the drawing at least as well as the captured one, up to
            // the stored joints' rounding to whole millimetres (the fit error of `fit_error`
            // uses them, the refinement the forward kinematics of the channels): 0.002 torso.
            let (before, after) = (
                p["fit_error"].as_f64().unwrap(),
                refined["fit_error"].as_f64().unwrap(),
            );
            assert!(after <= before + 2e-3, "{before} -> {after}");
            let channels = refined["channels"].as_object().unwrap();
            assert_eq!(channels["root"].as_array().unwrap().len(), 6);
        }
        // The traced pose itself stays where it is: bent by well under a degree.
        let own = refined.iter().find(|r| r["pose"] == 17).unwrap();
        assert!(
            own["refined"]["max_change_deg"].as_f64().unwrap() < 1.0,
            "{own}"
        );
        let refused = answer_line(
            &db,
            &refined_line.replace("\"refine\": true", "\"refine\": true, \"rerank\": false"),
            3,
        )
        .unwrap();
        assert!(refused.contains("`refine` needs"), "{refused}");
        let refused = answer_line(&db, &line.replace("\"k\": 5", "\"refine\": 1"), 2).unwrap();
        assert!(
            refused.contains("`refine` must be true or false"),
            "{refused}"
        );
    }

    #[test]
    fn a_stored_pose_finds_itself_and_is_laid_over_the_sketch() {
        let db = synthetic::random_database(60, 5);
        let line = sketch_json(&db, 17, 9, 250.0);
        let out = answer_line(&db, &line, 1).unwrap();
        let v: Value = serde_json::from_str(&out).unwrap();
        let results = v["results"].as_array().unwrap();
        assert_eq!(results.len(), 5);
        let first = &results[0];
        assert_eq!(first["score"], 90);
        assert!(v["micros"].is_u64());
        for key in ["pose", "score", "source", "view", "joints2d"] {
            assert!(first.get(key).is_some(), "{key} missing in {first}");
        }
        for key in ["subject", "trial", "frame", "description"] {
            assert!(first["source"].get(key).is_some(), "{key}");
        }
        for key in ["azimuth", "elevation", "roll"] {
            assert!(first["view"][key].is_number(), "{key}");
        }
        // Results are in ranking order: by fit error when re-ranked (the default), by score
        // with `"rerank": false`.
        let errors: Vec<f64> = results
            .iter()
            .map(|r| r["fit_error"].as_f64().unwrap())
            .collect();
        assert!(errors.windows(2).all(|w| w[0] <= w[1]), "{errors:?}");
        assert!(
            errors[0] < 0.01,
            "the traced pose fits almost exactly: {errors:?}"
        );
        let plain = answer_line(
            &db,
            &line.replace("\"k\": 5", "\"k\": 5, \"rerank\": false"),
            1,
        )
        .unwrap();
        let plain: Value = serde_json::from_str(&plain).unwrap();
        let scores: Vec<u64> = plain["results"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["score"].as_u64().unwrap())
            .collect();
        assert_eq!(scores.len(), 5);
        assert!(scores.windows(2).all(|w| w[0] >= w[1]), "{scores:?}");
        assert!(plain["results"][0].get("fit_error").is_none());
        // The pose itself is found from the view it was drawn from, and its joints, laid over
        // the sketch, land on the sketch's joints.
        let own = results.iter().find(|r| r["pose"] == 17).unwrap();
        assert_eq!(own["score"], 90);
        assert_eq!(
            (
                own["view"]["azimuth"].as_f64(),
                own["view"]["elevation"].as_f64()
            ),
            (Some(45.0), Some(30.0))
        );
        let sketch: Value = serde_json::from_str(&line).unwrap();
        for j in Joint::ALL {
            let (a, b) = (&sketch["joints"][j.name()], &own["joints2d"][j.name()]);
            let d = (a[0].as_f64().unwrap() - b[0].as_f64().unwrap()).abs()
                + (a[1].as_f64().unwrap() - b[1].as_f64().unwrap()).abs();
            assert!(d < 0.05, "{}: {a} vs {b}", j.name());
        }
    }

    #[test]
    fn bad_lines_get_errors_and_the_stream_goes_on() {
        let db = synthetic::random_database(20, 2);
        let good = sketch_json(&db, 3, 0, 100.0);
        let input = format!(
            "{good}\nnot json\n\n{{\"joints\": {{\"nose\": [1, 2]}}}}\n{{\"joints\": {{\"neck\": [1]}}}}\n\
{{\"joints\": {{}}, \"k\": -1}}\n{{\"joints\": {{}}, \"tolerance\": \"a\"}}\n{{\"k\": 3}}\n\
{{\"joints\": {{}}, \"colour\": 1}}\n[1, 2]\n{good}\r\n{{\"joints\": {{\"neck\": [0, 0], \"pelvis\": null}}}}"
        );
        let mut out = Vec::new();
        let stats = serve(&db, input.as_bytes(), &mut out).unwrap();
        let lines: Vec<Value> = String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 11, "one answer per non-blank line");
        assert_eq!(
            stats,
            ServeStats {
                answered: 3,
                errors: 8
            }
        );
        assert!(lines[0]["results"].is_array());
        let errors: Vec<&str> = lines[1..9]
            .iter()
            .map(|l| l["error"].as_str().unwrap())
            .collect();
        assert!(
            errors[0].starts_with("line 2: not valid JSON"),
            "{}",
            errors[0]
        );
        assert!(
            errors[1].starts_with("line 4: unknown joint `nose`"),
            "{}",
            errors[1]
        );
        assert!(
            errors[2].starts_with("line 5: joint `neck`"),
            "{}",
            errors[2]
        );
        assert!(errors[3].contains("`k` must be"), "{}", errors[3]);
        assert!(errors[4].contains("`tolerance` must be"), "{}", errors[4]);
        assert!(errors[5].contains("missing `joints`"), "{}", errors[5]);
        assert!(
            errors[6].contains("unknown field `colour`") && errors[6].contains("`refine`"),
            "{}",
            errors[6]
        );
        assert!(
            errors[7].starts_with("line 10: expected a JSON object"),
            "{}",
            errors[7]
        );
        assert_eq!(lines[9]["results"], lines[0]["results"], "CRLF is accepted");
        // One placed joint: nothing to compare, no results but no error either.
        assert_eq!(lines[10]["results"].as_array().map(Vec::len), Some(0));
    }

    #[test]
    fn coordinates_beyond_1e30_are_errors_and_up_to_it_answers_carry_numbers() {
        // Found by the hostile-input property tests: a joint at 3.4e38 (finite in f32) made the
        // overlay overflow, and the answer carried `null`s for the laid-over joints.
        let db = synthetic::random_database(20, 4);
        let out = answer_line(
            &db,
            r#"{"joints": {"pelvis": [0, 0], "neck": [3.4e38, 0]}}"#,
            1,
        );
        let v: Value = serde_json::from_str(&out.unwrap()).unwrap();
        let error = v["error"].as_str().unwrap();
        assert!(
            error.contains("joint `neck`") && error.contains("1e30"),
            "{error}"
        );
        for (a, b) in [(1e30, -1e30), (1e-30, 1e-30), (1e30, 1e-30), (0.0, 0.0)] {
            let line = format!(
                r#"{{"joints": {{"pelvis": [{a:e}, {b:e}], "neck": [{b:e}, {a:e}], "left_knee": [{a:e}, {a:e}]}}, "k": 3}}"#
            );
            let v: Value = serde_json::from_str(&answer_line(&db, &line, 1).unwrap()).unwrap();
            let results = v["results"].as_array().unwrap();
            assert!(!results.is_empty(), "{line}: {v}");
            for r in results {
                for xy in r["joints2d"].as_object().unwrap().values() {
                    assert!(xy[0].is_number() && xy[1].is_number(), "{line}: {xy}");
                }
            }
        }
    }

    #[test]
    fn overlong_and_non_utf8_lines_are_errors() {
        let db = synthetic::random_database(5, 2);
        let mut input = vec![b'{'; MAX_LINE_BYTES + 10];
        input.extend_from_slice(b"\n\xff\xfe\n");
        input.extend_from_slice(sketch_json(&db, 1, 0, 1.0).as_bytes());
        let mut out = Vec::new();
        let stats = serve(&db, &input[..], &mut out).unwrap();
        assert_eq!(
            stats,
            ServeStats {
                answered: 1,
                errors: 2
            }
        );
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("line 1: longer than"), "{text}");
        assert!(text.contains("line 2: not UTF-8"), "{text}");
    }
}
