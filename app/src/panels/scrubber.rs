//! The scrubber under the 3D view: the motion around the selected pose, from its source trial
//! ([`kamae_core::Database::clip_around`]) at the database's sampling. A slider over the clip's
//! frames, Play and Pause (at the clip's frame time, looping), the time from the match and the
//! frame number, and "Use this frame", which makes the frame shown the selected result. The 3D
//! view draws the frame as captured ([`crate::viewer::Viewer::show_frame`]).

use super::Action;
use crate::tokens;
use egui::RichText;
use kamae_core::Database;
use kamae_core::db::Clip;
use std::time::Duration;

/// Longest step of time one frame plays, seconds: after a pause in painting (the 3D view
/// hidden, the window minimised) playing goes on where it was, not a jump ahead.
pub const MAX_PLAY_STEP_S: f64 = 0.25;

/// The scrubber's state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scrubber {
    /// The pose and the seconds either side the clip was made for.
    made_for: Option<(u32, f32)>,
    /// The clip; `None` without the pose.
    clip: Option<Clip>,
    /// The frame shown, an index into the clip's poses.
    frame: usize,
    /// While playing: egui's input time of the last step, seconds, and the time played since
    /// the frame shown began, seconds.
    playing: Option<(f64, f64)>,
}

impl Scrubber {
    /// Follows the 3D view's pose: for a new `pose` (or new `seconds` either side) the clip
    /// around it is made anew, at the same frame when that is still in it, else at the pose,
    /// and playing stops for a new pose. `None` (no pose shown) forgets the clip.
    pub fn sync(&mut self, db: &Database, pose: Option<u32>, seconds: f32) {
        let wanted = pose.map(|p| (p, seconds));
        if wanted == self.made_for {
            return;
        }
        let shown = self.shown_pose();
        let same_pose = self.made_for.map(|(p, _)| p) == pose;
        self.made_for = wanted;
        self.clip = pose.and_then(|p| db.clip_around(p, seconds));
        self.frame = match (&self.clip, same_pose) {
            (Some(clip), true) => shown
                .and_then(|s| clip.ids.iter().position(|&id| id == s))
                .unwrap_or(clip.centre),
            (Some(clip), false) => clip.centre,
            (None, _) => 0,
        };
        if !same_pose || self.clip.is_none() {
            self.playing = None;
        }
    }

    /// The clip, when there is one.
    pub fn clip(&self) -> Option<&Clip> {
        self.clip.as_ref()
    }

    /// The database pose of the frame shown.
    pub fn shown_pose(&self) -> Option<u32> {
        self.clip.as_ref()?.ids.get(self.frame).copied()
    }

    /// The frame of the clip shown, when it is not the pose the clip is around.
    pub fn frame_away(&self) -> Option<u32> {
        let clip = self.clip.as_ref()?;
        (self.frame != clip.centre)
            .then(|| self.shown_pose())
            .flatten()
    }

    /// The index of the frame shown in the clip.
    pub fn frame(&self) -> usize {
        self.frame
    }

    /// Shows the clip's frame `index` (clamped to the clip).
    pub fn set_frame(&mut self, index: usize) {
        if let Some(clip) = &self.clip {
            self.frame = index.min(clip.ids.len().saturating_sub(1));
        }
    }

    /// Whether the clip is playing.
    pub fn is_playing(&self) -> bool {
        self.playing.is_some()
    }

    /// Seconds from the pose the clip is around to the frame shown (negative before it).
    pub fn offset_s(&self) -> f32 {
        self.clip.as_ref().map_or(0.0, |clip| {
            (self.frame as f32 - clip.centre as f32) * clip.frame_time_s
        })
    }

    /// Whether the clip can play: more than one frame, at a usable frame time.
    fn playable(&self) -> bool {
        self.clip
            .as_ref()
            .is_some_and(|c| c.ids.len() > 1 && c.frame_time_s.is_finite() && c.frame_time_s > 0.0)
    }

    /// Plays from the frame shown, starting at egui's input time `now_s`; pauses when playing.
    pub fn toggle_play(&mut self, now_s: f64) {
        self.playing = match self.playing {
            Some(_) => None,
            None if self.playable() => Some((now_s, 0.0)),
            None => None,
        };
    }

    /// Moves the frame on by the time since the last step (at most [`MAX_PLAY_STEP_S`]), at
    /// the clip's frame time, looping at the end; returns how long until the next frame is due.
    pub fn advance(&mut self, now_s: f64) -> Option<Duration> {
        let (last, played) = self.playing?;
        let Some(clip) = self.clip.as_ref().filter(|_| self.playable()) else {
            self.playing = None;
            return None;
        };
        let frame_time = f64::from(clip.frame_time_s);
        let played = played + (now_s - last).clamp(0.0, MAX_PLAY_STEP_S);
        let steps = (played / frame_time).floor();
        // Fewer than `MAX_PLAY_STEP_S / frame_time` steps, so the cast cannot overflow.
        self.frame = (self.frame + steps as usize) % clip.ids.len();
        let played = played - steps * frame_time;
        self.playing = Some((now_s, played));
        Some(Duration::from_secs_f64((frame_time - played).max(0.0)))
    }

    /// The scrubber, when the pose has a clip: the time from the match and the frame number,
    /// Play or Pause and the slider over the frames, then "Use this frame" and "Back to match"
    /// (enabled away from the match). Asks for a repaint when the next frame is due, only
    /// while playing. A pose whose trial has no other stored frame gets a line saying so.
    pub fn ui(&mut self, ui: &mut egui::Ui, db: &Database) -> Option<Action> {
        let last = self.clip.as_ref()?.ids.len().checked_sub(1)?;
        if last == 0 {
            ui.label(RichText::new(NO_CLIP).weak());
            return None;
        }
        let now_s = ui.input(|i| i.time);
        if let Some(next) = self.advance(now_s) {
            ui.ctx().request_repaint_after(next);
        }
        let mut action = None;
        let away = self.frame_away();
        // A caption of its own line, never wrapped: the time from the match and the frame.
        let frame = self
            .shown_pose()
            .and_then(|p| db.pose(p))
            .map_or_else(String::new, |p| format!(" · frame {}", p.frame));
        let how = if away.is_some() {
            "as captured"
        } else {
            "the match"
        };
        ui.add(
            egui::Label::new(format!(
                "{}{frame} · {how}",
                signed_seconds(self.offset_s())
            ))
            .truncate(),
        );
        ui.horizontal(|ui| {
            let text = if self.is_playing() { "Pause" } else { "Play" };
            let play = ui.add_enabled(
                self.playable(),
                egui::Button::new(text).min_size(tokens::SCRUB_BUTTON_SIZE),
            );
            if play.clicked() {
                self.toggle_play(now_s);
                ui.ctx().request_repaint();
            }
            let mut frame = self.frame;
            ui.spacing_mut().slider_width =
                (ui.available_width() - tokens::GAP_PX).max(tokens::MIN_TARGET_PX);
            let slider = ui
                .add(
                    egui::Slider::new(&mut frame, 0..=last)
                        .show_value(false)
                        .handle_shape(egui::style::HandleShape::Rect { aspect_ratio: 0.5 }),
                )
                .accessible_name("Clip frame");
            if slider.changed() {
                self.frame = frame;
                // Scrubbing takes the figure from the player.
                self.playing = None;
            }
        });
        // The buttons stay, disabled at the match, so the 3D view keeps its size.
        ui.horizontal_wrapped(|ui| {
            let use_frame = ui
                .add_enabled(away.is_some(), egui::Button::new("Use this frame"))
                .on_hover_text("Select this frame: fit its camera to the sketch and bend it");
            if use_frame.clicked()
                && let Some(pose) = away
            {
                action = Some(Action::UseClipFrame(pose));
            }
            let back = ui.add_enabled(away.is_some(), egui::Button::new("Back to match"));
            if back.clicked()
                && let Some(clip) = &self.clip
            {
                self.frame = clip.centre;
                self.playing = None;
            }
        });
        action
    }
}

/// What the scrubber says for a pose whose trial has no other stored frame.
pub const NO_CLIP: &str = "No other frames of this trial are stored.";

/// Seconds with a sign and two decimals: "−0.35 s", "+1.20 s", "0.00 s".
pub fn signed_seconds(seconds: f32) -> String {
    let hundredths = (seconds * 100.0).round();
    if hundredths == 0.0 || !hundredths.is_finite() {
        return "0.00 s".to_owned();
    }
    let sign = if hundredths < 0.0 { '−' } else { '+' };
    format!("{sign}{:.2} s", hundredths.abs() / 100.0)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn clip(len: usize, centre: usize, frame_time_s: f32) -> Scrubber {
        Scrubber {
            made_for: Some((centre as u32, 1.0)),
            clip: Some(Clip {
                ids: (0..len as u32).collect(),
                centre,
                frame_time_s,
            }),
            frame: centre,
            playing: None,
        }
    }

    #[test]
    fn playing_steps_at_the_frame_time_and_loops() {
        let mut s = clip(5, 2, 0.05);
        assert_eq!(s.advance(0.0), None, "paused");
        s.toggle_play(10.0);
        assert!(s.is_playing());
        // 0.12 s: two frames on, the next due in 0.03 s.
        let next = s.advance(10.12).unwrap();
        assert_eq!(s.frame(), 4);
        assert!((next.as_secs_f64() - 0.03).abs() < 1e-6, "{next:?}");
        // One more frame loops to the start.
        s.advance(10.16);
        assert_eq!(s.frame(), 0);
        assert!((s.offset_s() + 0.1).abs() < 1e-6);
        // A long gap plays at most MAX_PLAY_STEP_S.
        s.advance(100.0);
        assert_eq!(s.frame(), 0, "0.25 s later: five frames on, round the loop");
        s.toggle_play(100.0);
        assert!(!s.is_playing());
        assert_eq!(s.advance(101.0), None);
    }

    #[test]
    fn a_clip_of_one_frame_or_a_bad_frame_time_does_not_play() {
        let mut one = clip(1, 0, 0.05);
        one.toggle_play(0.0);
        assert!(!one.is_playing());
        let mut bad = clip(4, 1, 0.0);
        bad.toggle_play(0.0);
        assert!(!bad.is_playing());
        let mut nan = clip(4, 1, f32::NAN);
        nan.toggle_play(0.0);
        assert_eq!(nan.advance(1.0), None);
    }

    #[test]
    fn seconds_read_with_a_sign() {
        assert_eq!(signed_seconds(-0.35), "−0.35 s");
        assert_eq!(signed_seconds(1.2), "+1.20 s");
        assert_eq!(signed_seconds(0.001), "0.00 s");
        assert_eq!(signed_seconds(f32::NAN), "0.00 s");
    }

    #[test]
    fn a_new_pose_recentres_and_new_seconds_keep_the_frame() {
        // The built-in database: every sixth frame of whole trials, so poses have clips.
        let db = crate::default_database().unwrap();
        let pose = 1000;
        let mut s = Scrubber::default();
        s.sync(&db, Some(pose), 1.0);
        let clip = s.clip().cloned().expect("a clip");
        assert!(clip.ids.len() > 2, "{clip:?}");
        assert_eq!(s.shown_pose(), Some(pose));
        assert_eq!(s.frame_away(), None);
        s.set_frame(clip.centre - 1);
        assert_eq!(s.shown_pose(), Some(pose - 1));
        assert_eq!(s.frame_away(), Some(pose - 1));
        assert!(s.offset_s() < 0.0);
        s.toggle_play(0.0);
        s.sync(&db, Some(pose), 2.0);
        assert_eq!(s.shown_pose(), Some(pose - 1), "the frame stays");
        assert!(s.is_playing(), "and plays on");
        assert!(s.clip().unwrap().ids.len() > clip.ids.len());
        s.sync(&db, Some(pose + 1), 2.0);
        assert_eq!(s.shown_pose(), Some(pose + 1), "a new pose recentres");
        assert!(!s.is_playing());
        s.set_frame(usize::MAX);
        assert_eq!(s.frame(), s.clip().unwrap().ids.len() - 1);
        s.sync(&db, None, 2.0);
        assert!(s.clip().is_none());
        assert_eq!(s.shown_pose(), None);
    }
}
