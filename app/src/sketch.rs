//! The sketch being edited: placed joints, the joint to place next, and undo/redo.
//!
//! Plain data, no UI: the canvas and the template call these methods and the unit tests below
//! exercise them directly. Positions are in *canvas space* (logical pixels at zoom 1, x right,
//! y down, origin at the canvas centre), so the sketch does not depend on the window's size or
//! on the canvas's zoom and pan.

use glam::Vec2;
use kamae_core::{INPUT_ORDER, JOINT_COUNT, Joint, Sketch};

/// Most undo steps kept.
pub const MAX_UNDO_STEPS: usize = 200;

/// Seconds without a nudge after which the next nudge starts a new undo step.
pub const NUDGE_PAUSE_S: f64 = 1.0;

/// An edit of the whole sketch asked for by a button or a key (each one undo step).
#[must_use]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SketchEdit {
    /// Undo the last step.
    Undo,
    /// Redo the last undone step.
    Redo,
    /// Remove every joint.
    Clear,
    /// Mirror the figure left-right.
    Mirror,
    /// Remove one joint.
    Remove(Joint),
    /// Remove the selected joint, if any (Delete or Backspace on the canvas).
    RemoveSelected,
}

/// The editing model of a sketch.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SketchModel {
    joints: Sketch,
    /// The joint chosen on the template to place next, overriding the input order.
    chosen_next: Option<Joint>,
    /// The joint placed, moved or chosen last (what "Remove joint" removes).
    selected: Option<Joint>,
    undo: Vec<Sketch>,
    redo: Vec<Sketch>,
    /// The sketch before the gesture in progress, if any.
    gesture_start: Option<Sketch>,
    /// The joint nudged last and when (seconds), while its nudges are still one undo step:
    /// any other edit, a pointer gesture or a pause of [`NUDGE_PAUSE_S`] ends the run.
    nudge_run: Option<(Joint, f64)>,
    /// Bumped on every change of the joints, so observers can tell cheaply.
    revision: u64,
}

impl SketchModel {
    /// An empty sketch.
    pub fn new() -> SketchModel {
        SketchModel::default()
    }

    /// A model holding `joints`, with empty history.
    pub fn from_joints(joints: Sketch) -> SketchModel {
        let joints = joints.map(|p| p.filter(|p| p.is_finite()));
        SketchModel {
            joints,
            ..SketchModel::default()
        }
    }

    /// The placed joints, by joint index.
    pub fn joints(&self) -> &Sketch {
        &self.joints
    }

    /// Where `joint` is, if placed.
    pub fn position(&self, joint: Joint) -> Option<Vec2> {
        self.joints[joint.index()]
    }

    /// Number of placed joints.
    pub fn placed_count(&self) -> usize {
        self.joints.iter().flatten().count()
    }

    /// True when no joint is placed.
    pub fn is_empty(&self) -> bool {
        self.placed_count() == 0
    }

    /// A counter that changes whenever the joints change.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// The joint a tap on empty canvas places: the one chosen on the template, else the first
    /// joint of the input order not placed yet; `None` when all are placed and none is chosen.
    pub fn next_joint(&self) -> Option<Joint> {
        self.chosen_next.or_else(|| {
            INPUT_ORDER
                .iter()
                .copied()
                .find(|j| self.joints[j.index()].is_none())
        })
    }

    /// Chooses the joint to place next (a tap on the template); it may be placed already, in
    /// which case the next tap moves it.
    pub fn choose_next(&mut self, joint: Joint) {
        self.chosen_next = Some(joint);
        self.selected = Some(joint);
        self.nudge_run = None;
    }

    /// The joint that "Remove joint" would remove: the last one touched, if it is placed.
    pub fn selected(&self) -> Option<Joint> {
        self.selected.filter(|j| self.joints[j.index()].is_some())
    }

    /// Marks `joint` as the last one touched.
    pub fn select(&mut self, joint: Joint) {
        self.selected = Some(joint);
        self.nudge_run = None;
    }

    /// Selects the placed joint after the selected one in input order (`forward`) or before
    /// it, wrapping around; with none selected, the first placed joint (forward) or the last.
    /// Returns the joint selected, or `None` when no joint is placed.
    pub fn select_step(&mut self, forward: bool) -> Option<Joint> {
        let placed: Vec<Joint> = INPUT_ORDER
            .iter()
            .copied()
            .filter(|j| self.joints[j.index()].is_some())
            .collect();
        let current = self
            .selected()
            .and_then(|s| placed.iter().position(|&j| j == s));
        let count = placed.len();
        let index = match (current, forward) {
            (Some(i), true) => (i + 1) % count.max(1),
            (Some(i), false) => (i + count - 1) % count.max(1),
            (None, true) => 0,
            (None, false) => count.checked_sub(1)?,
        };
        let joint = *placed.get(index)?;
        self.select(joint);
        Some(joint)
    }

    /// Moves a placed `joint` by `by` (canvas units) at time `now` (seconds). Consecutive
    /// nudges of one joint are one undo step, until another edit, a pointer gesture or a pause
    /// of [`NUDGE_PAUSE_S`].
    pub fn nudge(&mut self, joint: Joint, by: Vec2, now: f64) {
        let Some(at) = self.joints[joint.index()] else {
            return;
        };
        let to = at + by;
        if !to.is_finite() || to == at {
            return;
        }
        let before = self.joints;
        self.joints[joint.index()] = Some(to);
        self.selected = Some(joint);
        self.changed();
        if self.gesture_start.is_some() {
            // Mid-drag: the drag's undo step takes the nudge in.
            return;
        }
        let continues = self
            .nudge_run
            .is_some_and(|(run_joint, last)| run_joint == joint && now - last <= NUDGE_PAUSE_S);
        if !continues {
            self.push_undo(before);
        }
        self.nudge_run = Some((joint, now));
    }

    /// The placed joint nearest `pos` within `radius`, if any.
    pub fn joint_near(&self, pos: Vec2, radius: f32) -> Option<Joint> {
        Joint::ALL
            .into_iter()
            .filter_map(|j| self.joints[j.index()].map(|p| (j, p.distance(pos))))
            .filter(|&(_, d)| d <= radius)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(j, _)| j)
    }

    fn push_undo(&mut self, before: Sketch) {
        // A new step of any kind ends a run of nudges.
        self.nudge_run = None;
        self.undo.push(before);
        if self.undo.len() > MAX_UNDO_STEPS {
            self.undo.remove(0);
        }
        self.redo.clear();
    }

    fn changed(&mut self) {
        self.revision += 1;
    }

    /// Places the next joint at `pos` as one undo step; returns the joint placed, or `None` when
    /// every joint is placed and none is chosen.
    pub fn place_next(&mut self, pos: Vec2) -> Option<Joint> {
        let joint = self.next_joint()?;
        self.place(joint, pos);
        Some(joint)
    }

    /// Places (or moves) `joint` at `pos` as one undo step. Non-finite positions are ignored.
    pub fn place(&mut self, joint: Joint, pos: Vec2) {
        if !pos.is_finite() {
            return;
        }
        let before = self.joints;
        self.joints[joint.index()] = Some(pos);
        self.after_placing(joint);
        if self.gesture_start.is_none() && before != self.joints {
            self.push_undo(before);
        }
        if before != self.joints {
            self.changed();
        }
    }

    fn after_placing(&mut self, joint: Joint) {
        self.selected = Some(joint);
        // Continue after the joint just placed, in input order, wrapping around.
        let rank = joint.input_rank();
        self.chosen_next = None;
        let following = INPUT_ORDER
            .iter()
            .cycle()
            .skip(rank)
            .take(JOINT_COUNT)
            .copied()
            .find(|j| self.joints[j.index()].is_none());
        if following != self.next_joint() {
            self.chosen_next = following;
        }
    }

    /// Starts a gesture (a press that may become a drag): everything until
    /// [`end_gesture`](Self::end_gesture) is one undo step.
    pub fn begin_gesture(&mut self) {
        self.nudge_run = None;
        if self.gesture_start.is_none() {
            self.gesture_start = Some(self.joints);
        }
    }

    /// True while a gesture is in progress.
    pub fn in_gesture(&self) -> bool {
        self.gesture_start.is_some()
    }

    /// Moves a placed joint during a gesture (no undo step of its own).
    pub fn drag_to(&mut self, joint: Joint, pos: Vec2) {
        if !pos.is_finite() || self.joints[joint.index()].is_none() {
            return;
        }
        if self.joints[joint.index()] != Some(pos) {
            self.joints[joint.index()] = Some(pos);
            self.selected = Some(joint);
            self.changed();
        }
    }

    /// Ends the gesture; it becomes one undo step if it changed the sketch.
    pub fn end_gesture(&mut self) {
        if let Some(before) = self.gesture_start.take()
            && before != self.joints
        {
            self.push_undo(before);
        }
    }

    /// Applies `edit`.
    pub fn apply(&mut self, edit: SketchEdit) {
        match edit {
            SketchEdit::Undo => {
                self.undo();
            }
            SketchEdit::Redo => {
                self.redo();
            }
            SketchEdit::Clear => self.clear(),
            SketchEdit::Mirror => self.mirror(),
            SketchEdit::Remove(joint) => self.remove(joint),
            SketchEdit::RemoveSelected => {
                if let Some(joint) = self.selected() {
                    self.remove(joint);
                }
            }
        }
    }

    /// Removes `joint` as one undo step.
    pub fn remove(&mut self, joint: Joint) {
        if self.joints[joint.index()].is_none() {
            return;
        }
        let before = self.joints;
        self.joints[joint.index()] = None;
        self.push_undo(before);
        self.chosen_next = None;
        self.selected = None;
        self.changed();
    }

    /// Removes every joint as one undo step.
    pub fn clear(&mut self) {
        if self.is_empty() {
            return;
        }
        let before = self.joints;
        self.joints = [None; JOINT_COUNT];
        self.push_undo(before);
        self.chosen_next = None;
        self.selected = None;
        self.changed();
    }

    /// Mirrors the sketch left-right as one undo step: positions flip about the vertical line
    /// through the middle of the placed joints, and the figure's left and right swap, so the
    /// result is the mirror image of the figure (facing the same way).
    pub fn mirror(&mut self) {
        let placed: Vec<Vec2> = self.joints.iter().flatten().copied().collect();
        let Some(first) = placed.first() else {
            return;
        };
        let (lo, hi) = placed
            .iter()
            .fold((first.x, first.x), |(lo, hi), p| (lo.min(p.x), hi.max(p.x)));
        let axis = (lo + hi) * 0.5;
        let before = self.joints;
        let mut mirrored = [None; JOINT_COUNT];
        for joint in Joint::ALL {
            mirrored[joint.mirrored().index()] =
                before[joint.index()].map(|p| Vec2::new(2.0 * axis - p.x, p.y));
        }
        self.joints = mirrored;
        self.chosen_next = self.chosen_next.map(Joint::mirrored);
        self.selected = self.selected.map(Joint::mirrored);
        if before != self.joints {
            self.push_undo(before);
            self.changed();
        }
    }

    /// True when there is something to undo.
    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    /// True when there is something to redo.
    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Undoes the last step; returns whether anything changed.
    pub fn undo(&mut self) -> bool {
        self.end_gesture();
        let Some(previous) = self.undo.pop() else {
            return false;
        };
        self.redo.push(self.joints);
        self.joints = previous;
        self.after_history_move();
        true
    }

    /// Redoes the last undone step; returns whether anything changed.
    pub fn redo(&mut self) -> bool {
        self.end_gesture();
        let Some(next) = self.redo.pop() else {
            return false;
        };
        self.undo.push(self.joints);
        self.joints = next;
        self.after_history_move();
        true
    }

    fn after_history_move(&mut self) {
        self.nudge_run = None;
        self.chosen_next = None;
        self.selected = None;
        self.changed();
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn p(x: f32, y: f32) -> Vec2 {
        Vec2::new(x, y)
    }

    #[test]
    fn taps_place_joints_in_input_order() {
        let mut m = SketchModel::new();
        for (i, &joint) in INPUT_ORDER.iter().enumerate() {
            assert_eq!(m.next_joint(), Some(joint));
            assert_eq!(m.place_next(p(i as f32, 0.0)), Some(joint));
        }
        assert_eq!(m.placed_count(), JOINT_COUNT);
        assert_eq!(m.next_joint(), None);
        assert_eq!(m.place_next(p(0.0, 0.0)), None);
    }

    #[test]
    fn choosing_on_the_template_skips_and_continues_after_the_choice() {
        let mut m = SketchModel::new();
        m.place_next(p(0.0, 0.0)); // neck
        m.choose_next(Joint::LeftElbow);
        assert_eq!(m.next_joint(), Some(Joint::LeftElbow));
        assert_eq!(m.place_next(p(1.0, 1.0)), Some(Joint::LeftElbow));
        // Continues with the joint after it in input order...
        assert_eq!(m.next_joint(), Some(Joint::LeftWrist));
        m.place_next(p(2.0, 2.0));
        assert_eq!(m.next_joint(), Some(Joint::RightKnee));
        // ...and choosing a placed joint re-places it.
        m.choose_next(Joint::Neck);
        m.place_next(p(5.0, 5.0));
        assert_eq!(m.position(Joint::Neck), Some(p(5.0, 5.0)));
        assert_eq!(m.placed_count(), 3);
    }

    #[test]
    fn undo_and_redo_walk_the_history() {
        let mut m = SketchModel::new();
        m.place_next(p(0.0, 0.0));
        m.place_next(p(0.0, 10.0));
        let two = *m.joints();
        m.place_next(p(-5.0, 3.0));
        assert!(m.undo());
        assert_eq!(m.joints(), &two);
        assert!(m.undo());
        assert_eq!(m.placed_count(), 1);
        assert!(m.redo());
        assert_eq!(m.joints(), &two);
        // A new edit clears the redo stack.
        m.place_next(p(9.0, 9.0));
        assert!(!m.can_redo());
        assert!(m.undo() && m.undo() && m.undo());
        assert!(m.is_empty());
        assert!(!m.undo());
    }

    #[test]
    fn a_gesture_is_one_undo_step_and_a_tap_without_motion_is_none() {
        let mut m = SketchModel::new();
        m.place_next(p(0.0, 0.0));
        m.place_next(p(0.0, 10.0));
        let before = *m.joints();
        m.begin_gesture();
        for i in 0..20 {
            m.drag_to(Joint::Pelvis, p(i as f32, 10.0 + i as f32));
        }
        m.end_gesture();
        assert_eq!(m.position(Joint::Pelvis), Some(p(19.0, 29.0)));
        assert!(m.undo());
        assert_eq!(m.joints(), &before);
        // A press that does not move leaves no step behind.
        let steps = m.undo.len();
        m.begin_gesture();
        m.end_gesture();
        assert_eq!(m.undo.len(), steps);
        // Place-on-press then drag is one step too.
        m.begin_gesture();
        m.place_next(p(3.0, 3.0));
        m.drag_to(Joint::Pelvis, p(4.0, 4.0));
        m.end_gesture();
        assert_eq!(m.undo.len(), steps + 1);
    }

    #[test]
    fn remove_clear_and_mirror() {
        let mut m = SketchModel::new();
        m.place(Joint::Neck, p(0.0, 0.0));
        m.place(Joint::RightWrist, p(-10.0, 5.0));
        m.place(Joint::LeftWrist, p(30.0, 5.0));
        m.mirror();
        // The axis is x = 10: the right wrist (was at -10) is now the left wrist at 30, etc.
        assert_eq!(m.position(Joint::LeftWrist), Some(p(30.0, 5.0)));
        assert_eq!(m.position(Joint::RightWrist), Some(p(-10.0, 5.0)));
        assert_eq!(m.position(Joint::Neck), Some(p(20.0, 0.0)));
        m.remove(Joint::Neck);
        assert_eq!(m.position(Joint::Neck), None);
        assert_eq!(m.next_joint(), Some(Joint::Neck));
        m.clear();
        assert!(m.is_empty());
        assert!(m.undo());
        assert_eq!(m.placed_count(), 2);
    }

    #[test]
    fn tab_order_follows_the_input_order_of_placed_joints() {
        let mut m = SketchModel::new();
        assert_eq!(m.select_step(true), None);
        m.place(Joint::Pelvis, p(0.0, 30.0));
        m.place(Joint::Neck, p(0.0, 0.0));
        m.place(Joint::LeftWrist, p(9.0, 0.0));
        m.selected = None;
        assert_eq!(m.select_step(true), Some(Joint::Neck));
        assert_eq!(m.select_step(true), Some(Joint::Pelvis));
        assert_eq!(m.select_step(true), Some(Joint::LeftWrist));
        assert_eq!(m.select_step(true), Some(Joint::Neck));
        assert_eq!(m.select_step(false), Some(Joint::LeftWrist));
        m.selected = None;
        assert_eq!(m.select_step(false), Some(Joint::LeftWrist));
    }

    #[test]
    fn a_run_of_nudges_is_one_undo_step_until_a_pause_or_another_edit() {
        let mut m = SketchModel::new();
        m.place(Joint::Neck, p(0.0, 0.0));
        m.place(Joint::Pelvis, p(0.0, 30.0));
        let steps = m.undo.len();
        for i in 0..5 {
            m.nudge(Joint::Neck, p(1.0, 0.0), f64::from(i) * 0.1);
        }
        assert_eq!(m.position(Joint::Neck), Some(p(5.0, 0.0)));
        assert_eq!(m.undo.len(), steps + 1);
        // Another joint, or the same after a pause, is a new step.
        m.nudge(Joint::Pelvis, p(0.0, 1.0), 0.5);
        m.nudge(Joint::Pelvis, p(0.0, 1.0), 0.5 + NUDGE_PAUSE_S + 0.1);
        assert_eq!(m.undo.len(), steps + 3);
        // Another kind of edit ends the run.
        m.mirror();
        m.nudge(Joint::Pelvis, p(0.0, 1.0), 2.0);
        assert_eq!(m.undo.len(), steps + 5);
        m.undo();
        m.undo();
        m.undo();
        m.undo();
        assert_eq!(m.position(Joint::Neck), Some(p(5.0, 0.0)));
        assert!(m.undo());
        assert_eq!(m.position(Joint::Neck), Some(p(0.0, 0.0)));
        // Delete removes the selected joint.
        m.select(Joint::Pelvis);
        m.apply(SketchEdit::RemoveSelected);
        assert_eq!(m.position(Joint::Pelvis), None);
    }

    #[test]
    fn the_nearest_joint_within_reach_is_grabbed() {
        let mut m = SketchModel::new();
        m.place(Joint::Neck, p(0.0, 0.0));
        m.place(Joint::Pelvis, p(0.0, 30.0));
        assert_eq!(m.joint_near(p(0.0, 12.0), 22.0), Some(Joint::Neck));
        assert_eq!(m.joint_near(p(0.0, 18.0), 22.0), Some(Joint::Pelvis));
        assert_eq!(m.joint_near(p(50.0, 0.0), 22.0), None);
        m.place(Joint::Neck, p(f32::NAN, 0.0));
        assert_eq!(m.position(Joint::Neck), Some(p(0.0, 0.0)));
    }
}
