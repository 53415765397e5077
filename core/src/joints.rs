//! The ten major joints: one table, used by every crate, file and label.
//!
//! Index order is the storage order of features and positions; the *input order* is the order in
//! which the app asks the artist to place joints (neck, pelvis, right arm, left arm, right leg,
//! left leg). Left and right are the figure's own sides.

use serde::{Deserialize, Serialize};

/// Number of major joints.
pub const JOINT_COUNT: usize = 10;

/// One of the ten major joints. The discriminant is the joint's index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[repr(u8)]
pub enum Joint {
    /// The waist, at the skeleton's root.
    Pelvis = 0,
    /// The base of the neck.
    Neck = 1,
    /// The figure's right elbow.
    RightElbow = 2,
    /// The figure's right wrist.
    RightWrist = 3,
    /// The figure's left elbow.
    LeftElbow = 4,
    /// The figure's left wrist.
    LeftWrist = 5,
    /// The figure's right knee.
    RightKnee = 6,
    /// The figure's right ankle.
    RightAnkle = 7,
    /// The figure's left knee.
    LeftKnee = 8,
    /// The figure's left ankle.
    LeftAnkle = 9,
}

/// The order in which the app asks for joints (the paper's order).
pub const INPUT_ORDER: [Joint; JOINT_COUNT] = [
    Joint::Neck,
    Joint::Pelvis,
    Joint::RightElbow,
    Joint::RightWrist,
    Joint::LeftElbow,
    Joint::LeftWrist,
    Joint::RightKnee,
    Joint::RightAnkle,
    Joint::LeftKnee,
    Joint::LeftAnkle,
];

/// The bones of the stick figure, as pairs of joints.
pub const STICK_BONES: [(Joint, Joint); 9] = [
    (Joint::Neck, Joint::Pelvis),
    (Joint::Neck, Joint::RightElbow),
    (Joint::RightElbow, Joint::RightWrist),
    (Joint::Neck, Joint::LeftElbow),
    (Joint::LeftElbow, Joint::LeftWrist),
    (Joint::Pelvis, Joint::RightKnee),
    (Joint::RightKnee, Joint::RightAnkle),
    (Joint::Pelvis, Joint::LeftKnee),
    (Joint::LeftKnee, Joint::LeftAnkle),
];

/// Which side of the figure a joint is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Side {
    /// On the spine (pelvis, neck).
    Centre,
    /// The figure's left.
    Left,
    /// The figure's right.
    Right,
}

impl Joint {
    /// All joints in index order.
    pub const ALL: [Joint; JOINT_COUNT] = [
        Joint::Pelvis,
        Joint::Neck,
        Joint::RightElbow,
        Joint::RightWrist,
        Joint::LeftElbow,
        Joint::LeftWrist,
        Joint::RightKnee,
        Joint::RightAnkle,
        Joint::LeftKnee,
        Joint::LeftAnkle,
    ];

    /// The joint's index (0..10), its position in features and position arrays.
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The joint at `index`, if there is one.
    pub fn from_index(index: usize) -> Option<Joint> {
        Self::ALL.get(index).copied()
    }

    /// The snake-case name used as the key in every file, JSON line and label.
    pub const fn name(self) -> &'static str {
        match self {
            Joint::Pelvis => "pelvis",
            Joint::Neck => "neck",
            Joint::RightElbow => "right_elbow",
            Joint::RightWrist => "right_wrist",
            Joint::LeftElbow => "left_elbow",
            Joint::LeftWrist => "left_wrist",
            Joint::RightKnee => "right_knee",
            Joint::RightAnkle => "right_ankle",
            Joint::LeftKnee => "left_knee",
            Joint::LeftAnkle => "left_ankle",
        }
    }

    /// A human-readable label ("Right elbow").
    pub const fn label(self) -> &'static str {
        match self {
            Joint::Pelvis => "Pelvis",
            Joint::Neck => "Neck",
            Joint::RightElbow => "Right elbow",
            Joint::RightWrist => "Right wrist",
            Joint::LeftElbow => "Left elbow",
            Joint::LeftWrist => "Left wrist",
            Joint::RightKnee => "Right knee",
            Joint::RightAnkle => "Right ankle",
            Joint::LeftKnee => "Left knee",
            Joint::LeftAnkle => "Left ankle",
        }
    }

    /// The joint with this [`name`](Joint::name), if any.
    pub fn from_name(name: &str) -> Option<Joint> {
        Self::ALL.into_iter().find(|j| j.name() == name)
    }

    /// 1-based position in [`INPUT_ORDER`].
    pub fn input_rank(self) -> usize {
        INPUT_ORDER
            .iter()
            .position(|&j| j == self)
            .map_or(0, |p| p + 1)
    }

    /// The same joint on the other side of the figure (centre joints map to themselves).
    pub const fn mirrored(self) -> Joint {
        match self {
            Joint::Pelvis => Joint::Pelvis,
            Joint::Neck => Joint::Neck,
            Joint::RightElbow => Joint::LeftElbow,
            Joint::RightWrist => Joint::LeftWrist,
            Joint::LeftElbow => Joint::RightElbow,
            Joint::LeftWrist => Joint::RightWrist,
            Joint::RightKnee => Joint::LeftKnee,
            Joint::RightAnkle => Joint::LeftAnkle,
            Joint::LeftKnee => Joint::RightKnee,
            Joint::LeftAnkle => Joint::RightAnkle,
        }
    }

    /// Which side of the figure the joint is on.
    pub const fn side(self) -> Side {
        match self {
            Joint::Pelvis | Joint::Neck => Side::Centre,
            Joint::LeftElbow | Joint::LeftWrist | Joint::LeftKnee | Joint::LeftAnkle => Side::Left,
            _ => Side::Right,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_matches_the_contract() {
        let expected = [
            (0, "pelvis", 2),
            (1, "neck", 1),
            (2, "right_elbow", 3),
            (3, "right_wrist", 4),
            (4, "left_elbow", 5),
            (5, "left_wrist", 6),
            (6, "right_knee", 7),
            (7, "right_ankle", 8),
            (8, "left_knee", 9),
            (9, "left_ankle", 10),
        ];
        for (index, name, rank) in expected {
            let joint = Joint::from_index(index).unwrap();
            assert_eq!(joint.index(), index);
            assert_eq!(joint.name(), name);
            assert_eq!(joint.input_rank(), rank);
            assert_eq!(Joint::from_name(name), Some(joint));
        }
        assert_eq!(Joint::from_index(10), None);
        assert_eq!(Joint::from_name("hip"), None);
    }

    #[test]
    fn mirroring_is_an_involution_that_swaps_sides() {
        for j in Joint::ALL {
            assert_eq!(j.mirrored().mirrored(), j);
            match j.side() {
                Side::Centre => assert_eq!(j.mirrored(), j),
                Side::Left => assert_eq!(j.mirrored().side(), Side::Right),
                Side::Right => assert_eq!(j.mirrored().side(), Side::Left),
            }
        }
    }
}
