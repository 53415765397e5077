//! The BVH text: `HIERARCHY`, then `MOTION`.
//!
//! # Grammar
//! ```text
//! HIERARCHY
//! ROOT name { OFFSET x y z  CHANNELS n c1 … cn  (JOINT … | End Site { OFFSET x y z })* }
//! MOTION
//! Frames: N
//! Frame Time: T
//! N lines of values, one per channel of the hierarchy in the order the joints are listed
//! ```
//! The hierarchy is read as a stream of blank-separated tokens, so its layout (one keyword a
//! line, or several, braces anywhere) does not matter; keywords are case-insensitive. A joint
//! has at most one `OFFSET` and one `CHANNELS` (0 to 6 distinct channels of
//! `Xposition Yposition Zposition Xrotation Yrotation Zrotation`, in any order), its `JOINT`
//! children and at most one `End Site`. `Frames:` and `Frame Time:` may be separated from their
//! numbers by blanks or tabs. Each motion line has exactly one number per channel; blank lines
//! are skipped. LF and CRLF (also mixed in one file) and a UTF-8 byte order mark are accepted.
//!
//! # Bounds
//! At most [`MAX_JOINTS`] joints, [`MAX_DEPTH`] levels of nesting, [`MAX_FRAMES`] frames and
//! [`MAX_VALUES`] values in all. Nothing is allocated by a count read from the file: the frames
//! are stored as the lines are read (reserved at most by the file's own length), so memory is
//! bounded by the size of the file.

use super::{BvhError, ErrorKind};
use std::path::Path;

/// Most joints a hierarchy may have (the ROOT included).
pub const MAX_JOINTS: usize = 1024;
/// Deepest nesting of joints.
pub const MAX_DEPTH: usize = 256;
/// Most frames a motion may declare.
pub const MAX_FRAMES: usize = 10_000_000;
/// Most values (frames × channels) a motion may declare.
pub const MAX_VALUES: usize = 1 << 28;
/// Largest accepted magnitude of an offset or a position value, in file units.
pub const MAX_LENGTH_UNITS: f64 = 1e6;
/// Largest accepted magnitude of a rotation value, degrees (1000 radians, as for AMC).
pub const MAX_ROTATION_DEGREES: f64 = 57_295.78;
/// Longest accepted frame time, seconds.
pub const MAX_FRAME_TIME_S: f64 = 3600.0;

/// One channel of a BVH joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    /// `Xposition`, file units.
    Xposition,
    /// `Yposition`, file units.
    Yposition,
    /// `Zposition`, file units.
    Zposition,
    /// `Xrotation`, degrees.
    Xrotation,
    /// `Yrotation`, degrees.
    Yrotation,
    /// `Zrotation`, degrees.
    Zrotation,
}

impl Channel {
    /// The channel named `token` (case-insensitive), if it is one.
    pub fn from_name(token: &str) -> Option<Channel> {
        Some(match token.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }

    /// True for the three rotations.
    pub fn is_rotation(self) -> bool {
        matches!(
            self,
            Channel::Xrotation | Channel::Yrotation | Channel::Zrotation
        )
    }

    /// The axis: 0 for x, 1 for y, 2 for z.
    pub fn axis(self) -> usize {
        match self {
            Channel::Xposition | Channel::Xrotation => 0,
            Channel::Yposition | Channel::Yrotation => 1,
            Channel::Zposition | Channel::Zrotation => 2,
        }
    }

    /// The name as BVH writes it.
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }
}

/// One joint of the hierarchy (the ROOT is joint 0).
#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    /// The name after `ROOT` or `JOINT`.
    pub name: String,
    /// The parent joint's index; `None` for the ROOT. Parents come before children.
    pub parent: Option<usize>,
    /// `OFFSET`: the joint's position in its parent's frame, file units.
    pub offset: [f64; 3],
    /// `CHANNELS`, in the order listed (and of the motion's values).
    pub channels: Vec<Channel>,
    /// Index of the joint's first value within a frame.
    pub first_value: usize,
    /// The `End Site`'s `OFFSET`, if the joint has one.
    pub end_site: Option<[f64; 3]>,
    /// The line of the joint's `ROOT` or `JOINT` keyword.
    pub line: usize,
}

/// A parsed BVH file: its hierarchy and its motion, in file units and degrees.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    /// The joints in the order the file lists them (depth first; the ROOT first).
    pub joints: Vec<BvhJoint>,
    /// `Frame Time`, seconds per frame (finite, above 0).
    pub frame_time: f64,
    /// Values per frame: the channels of every joint, in joint order.
    pub channel_count: usize,
    /// The motion, frame after frame (`frames × channel_count` values), as the file writes
    /// them: positions in file units, rotations in degrees.
    pub values: Vec<f32>,
    /// The line of the first motion line (frame 0), for messages.
    pub first_frame_line: usize,
}

impl Bvh {
    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.values
            .len()
            .checked_div(self.channel_count)
            .unwrap_or(0)
    }

    /// The values of frame `index` (0-based).
    pub fn frame(&self, index: usize) -> Option<&[f32]> {
        let start = index.checked_mul(self.channel_count)?;
        self.values
            .get(start..start.checked_add(self.channel_count)?)
    }

    /// The index of the joint named `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// What a joint map's entry `name` names: the joint of that name (`(index, false)`), or,
    /// for `"NAME End Site"`, the End Site of joint `NAME` (`(index of NAME, true)`).
    pub fn site(&self, name: &str) -> Option<(usize, bool)> {
        if let Some(j) = self.joint_index(name) {
            return Some((j, false));
        }
        let owner = name.strip_suffix(" End Site")?;
        let j = self.joint_index(owner)?;
        self.joints.get(j)?.end_site.map(|_| (j, true))
    }

    /// The joints' children, by joint index, in file order.
    pub fn children(&self) -> Vec<Vec<usize>> {
        let mut children = vec![Vec::new(); self.joints.len()];
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent
                && let Some(c) = children.get_mut(p)
            {
                c.push(i);
            }
        }
        children
    }
}

/// A problem at a line of the file (named by the caller).
type Failure = (usize, ErrorKind);

/// Where the token reader is in the grammar.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Expect {
    /// `HIERARCHY`.
    Hierarchy,
    /// `ROOT`.
    Root,
    /// The joint's name after `ROOT` / `JOINT`.
    Name { root: bool },
    /// `{` opening a joint.
    OpenJoint,
    /// `OFFSET`, `CHANNELS`, `JOINT`, `End` or `}` inside a joint.
    InJoint,
    /// Three numbers after `OFFSET`.
    Offset { have: usize },
    /// The channel count after `CHANNELS`.
    ChannelCount,
    /// Channel names.
    ChannelNames { left: usize },
    /// `Site` after `End`.
    Site,
    /// `{` opening an End Site.
    OpenSite,
    /// `OFFSET` in an End Site.
    SiteOffsetKeyword,
    /// The End Site's numbers.
    SiteOffset { have: usize },
    /// `}` closing an End Site.
    CloseSite,
    /// `MOTION` after the ROOT closed.
    Motion,
    /// `Frames:`.
    Frames,
    /// The number after `Frames:`.
    FrameCount,
    /// `Frame` of `Frame Time:`.
    FrameTimeFrame,
    /// `Time:`.
    FrameTimeTime,
    /// The number after `Frame Time:`.
    FrameTime,
}

/// The reader's state while it reads the hierarchy and the motion header.
struct Reader {
    expect: Expect,
    joints: Vec<BvhJoint>,
    /// The open joints, innermost last.
    stack: Vec<usize>,
    /// Per joint: whether `OFFSET` and `CHANNELS` were given.
    has_offset: Vec<bool>,
    has_channels: Vec<bool>,
    /// The End Site being read.
    site: [f64; 3],
    channel_count: usize,
    frames: Option<usize>,
    frames_line: usize,
    frame_time: Option<f64>,
}

/// Parses a BVH file's text. `path` only names the file in errors.
pub fn parse_bvh(text: &str, path: &Path) -> Result<Bvh, BvhError> {
    parse(text).map_err(|(line, kind)| BvhError::new(path, Some(line), kind))
}

fn parse(text: &str) -> Result<Bvh, Failure> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut reader = Reader {
        expect: Expect::Hierarchy,
        joints: Vec::new(),
        stack: Vec::new(),
        has_offset: Vec::new(),
        has_channels: Vec::new(),
        site: [0.0; 3],
        channel_count: 0,
        frames: None,
        frames_line: 0,
        frame_time: None,
    };
    let mut lines = text.split('\n').enumerate().map(|(i, l)| (i + 1, l));
    let mut last_line = 1;
    // The hierarchy and the motion header, token by token.
    for (line, content) in lines.by_ref() {
        last_line = line;
        for token in content.split_ascii_whitespace() {
            reader.token(token, line)?;
        }
        if reader.frame_time.is_some() {
            break;
        }
    }
    if reader.frame_time.is_none() {
        return Err((last_line, reader.missing()));
    }
    let declared = reader.frames.unwrap_or(0);
    let channel_count = reader.channel_count;
    let declared_values = declared.saturating_mul(channel_count);
    if declared > MAX_FRAMES || declared_values > MAX_VALUES {
        return Err((
            reader.frames_line,
            ErrorKind::TooLarge {
                what: "the motion",
                count: declared_values.max(declared),
                max: if declared > MAX_FRAMES {
                    MAX_FRAMES
                } else {
                    MAX_VALUES
                },
            },
        ));
    }
    // Each value takes at least two bytes ("0 "), so the file's length bounds the reservation.
    let mut values: Vec<f32> = Vec::with_capacity(declared_values.min(text.len() / 2));
    let limits: Vec<f64> = reader
        .joints
        .iter()
        .flat_map(|j| j.channels.iter())
        .map(|c| {
            if c.is_rotation() {
                MAX_ROTATION_DEGREES
            } else {
                MAX_LENGTH_UNITS
            }
        })
        .collect();
    let mut first_frame_line = None;
    let mut frames = 0usize;
    for (line, content) in lines {
        let mut tokens = content.split_ascii_whitespace().peekable();
        if tokens.peek().is_none() {
            continue;
        }
        last_line = line;
        if frames == declared {
            return Err((
                line,
                ErrorKind::FrameCountMismatch {
                    declared,
                    found: "more",
                },
            ));
        }
        first_frame_line.get_or_insert(line);
        let mut found = 0;
        for token in tokens {
            if found < channel_count {
                let value = number(token).map_err(|k| (line, k))?;
                if value.abs() > limits[found] {
                    return Err((
                        line,
                        ErrorKind::OutOfRange {
                            what: format!("value {} of the frame", found + 1),
                            value,
                            max: limits[found],
                        },
                    ));
                }
                values.push(value as f32);
            }
            found += 1;
        }
        if found != channel_count {
            return Err((
                line,
                ErrorKind::WrongValueCount {
                    expected: channel_count,
                    found,
                },
            ));
        }
        frames += 1;
    }
    if frames != declared {
        return Err((
            last_line,
            ErrorKind::FrameCountMismatch {
                declared,
                found: "fewer",
            },
        ));
    }
    let Some(frame_time) = reader.frame_time else {
        return Err((last_line, ErrorKind::Missing("Frame Time:")));
    };
    Ok(Bvh {
        joints: reader.joints,
        frame_time,
        channel_count,
        values,
        first_frame_line: first_frame_line.unwrap_or(last_line),
    })
}

/// A finite number, or what is wrong with `token`.
fn number(token: &str) -> Result<f64, ErrorKind> {
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(ErrorKind::NotFinite(token.to_owned())),
        Err(_) => Err(ErrorKind::NotANumber(token.to_owned())),
    }
}

fn expected(what: &'static str, found: &str) -> ErrorKind {
    ErrorKind::Expected {
        expected: what,
        found: found.chars().take(80).collect(),
    }
}

impl Reader {
    /// What the file lacks when it ends here.
    fn missing(&self) -> ErrorKind {
        let what = match self.expect {
            Expect::Hierarchy => "HIERARCHY",
            Expect::Root => "ROOT",
            Expect::Motion => "MOTION",
            Expect::Frames | Expect::FrameCount => "Frames:",
            Expect::FrameTimeFrame | Expect::FrameTimeTime | Expect::FrameTime => "Frame Time:",
            _ => "`}` closing the joints (the braces are unbalanced)",
        };
        ErrorKind::Missing(what)
    }

    /// The innermost open joint.
    fn current(&self, line: usize) -> Result<usize, Failure> {
        self.stack
            .last()
            .copied()
            .ok_or((line, ErrorKind::Missing("an open joint")))
    }

    fn token(&mut self, token: &str, line: usize) -> Result<(), Failure> {
        let lower = token.to_ascii_lowercase();
        let at = |kind| (line, kind);
        match self.expect {
            Expect::Hierarchy => {
                if lower != "hierarchy" {
                    return Err(at(expected("HIERARCHY", token)));
                }
                self.expect = Expect::Root;
            }
            Expect::Root => {
                if lower != "root" {
                    return Err(at(expected("ROOT", token)));
                }
                self.expect = Expect::Name { root: true };
            }
            Expect::Name { root } => self.open_joint(token, root, line)?,
            Expect::OpenJoint => {
                if token != "{" {
                    return Err(at(expected("`{` after the joint's name", token)));
                }
                self.expect = Expect::InJoint;
            }
            Expect::InJoint => match lower.as_str() {
                "offset" => {
                    let j = self.current(line)?;
                    if std::mem::replace(&mut self.has_offset[j], true) {
                        return Err(at(ErrorKind::DuplicateKeyword("OFFSET")));
                    }
                    self.expect = Expect::Offset { have: 0 };
                }
                "channels" => {
                    let j = self.current(line)?;
                    if std::mem::replace(&mut self.has_channels[j], true) {
                        return Err(at(ErrorKind::DuplicateKeyword("CHANNELS")));
                    }
                    self.expect = Expect::ChannelCount;
                }
                "joint" => self.expect = Expect::Name { root: false },
                "end" => self.expect = Expect::Site,
                "}" => self.close_joint(line)?,
                "root" => return Err(at(ErrorKind::SecondRoot)),
                "motion" => {
                    let j = self.current(line)?;
                    return Err(at(ErrorKind::Unclosed {
                        joint: self.joints[j].name.clone(),
                        open: self.stack.len(),
                    }));
                }
                _ => {
                    return Err(at(expected(
                        "OFFSET, CHANNELS, JOINT, End Site or `}`",
                        token,
                    )));
                }
            },
            Expect::Offset { have } => {
                let j = self.current(line)?;
                let v = length(number(token).map_err(at)?, "an OFFSET value").map_err(at)?;
                self.joints[j].offset[have] = v;
                self.expect = if have == 2 {
                    Expect::InJoint
                } else {
                    Expect::Offset { have: have + 1 }
                };
            }
            Expect::ChannelCount => {
                let n: usize = token
                    .parse()
                    .ok()
                    .filter(|&n| n <= 6)
                    .ok_or_else(|| at(expected("a channel count from 0 to 6", token)))?;
                self.expect = if n == 0 {
                    Expect::InJoint
                } else {
                    Expect::ChannelNames { left: n }
                };
            }
            Expect::ChannelNames { left } => {
                let j = self.current(line)?;
                let Some(channel) = Channel::from_name(token) else {
                    return Err(at(ErrorKind::BadChannel(token.chars().take(80).collect())));
                };
                let joint = &mut self.joints[j];
                if joint.channels.contains(&channel) {
                    return Err(at(ErrorKind::DuplicateChannel {
                        joint: joint.name.clone(),
                        channel: channel.name(),
                    }));
                }
                joint.channels.push(channel);
                self.channel_count += 1;
                self.expect = if left == 1 {
                    Expect::InJoint
                } else {
                    Expect::ChannelNames { left: left - 1 }
                };
            }
            Expect::Site => {
                if lower != "site" {
                    return Err(at(expected("`Site` after `End`", token)));
                }
                let j = self.current(line)?;
                if self.joints[j].end_site.is_some() {
                    return Err(at(ErrorKind::DuplicateKeyword("End Site")));
                }
                self.expect = Expect::OpenSite;
            }
            Expect::OpenSite => {
                if token != "{" {
                    return Err(at(expected("`{` after End Site", token)));
                }
                self.expect = Expect::SiteOffsetKeyword;
            }
            Expect::SiteOffsetKeyword => {
                if lower != "offset" {
                    return Err(at(expected("OFFSET in the End Site", token)));
                }
                self.expect = Expect::SiteOffset { have: 0 };
            }
            Expect::SiteOffset { have } => {
                let v = length(number(token).map_err(at)?, "an OFFSET value").map_err(at)?;
                self.site[have] = v;
                self.expect = if have == 2 {
                    Expect::CloseSite
                } else {
                    Expect::SiteOffset { have: have + 1 }
                };
            }
            Expect::CloseSite => {
                if token != "}" {
                    return Err(at(expected("`}` closing the End Site", token)));
                }
                let j = self.current(line)?;
                self.joints[j].end_site = Some(self.site);
                self.expect = Expect::InJoint;
            }
            Expect::Motion => {
                if lower == "root" {
                    return Err(at(ErrorKind::SecondRoot));
                }
                if token == "}" {
                    return Err(at(ErrorKind::Unbalanced));
                }
                if lower != "motion" {
                    return Err(at(expected("MOTION after the hierarchy", token)));
                }
                self.expect = Expect::Frames;
            }
            Expect::Frames => {
                // `Frames:` or `Frames` `:`-less variants are not BVH; only `Frames:`.
                if lower != "frames:" {
                    return Err(at(expected("Frames:", token)));
                }
                self.expect = Expect::FrameCount;
            }
            Expect::FrameCount => {
                let n: usize = token
                    .parse()
                    .map_err(|_| at(expected("a whole number of frames", token)))?;
                self.frames = Some(n);
                self.frames_line = line;
                self.expect = Expect::FrameTimeFrame;
            }
            Expect::FrameTimeFrame => {
                if lower != "frame" {
                    return Err(at(expected("Frame Time:", token)));
                }
                self.expect = Expect::FrameTimeTime;
            }
            Expect::FrameTimeTime => {
                if lower != "time:" {
                    return Err(at(expected("Frame Time:", token)));
                }
                self.expect = Expect::FrameTime;
            }
            Expect::FrameTime => {
                if self.frame_time.is_some() {
                    // The rest of the `Frame Time:` line.
                    return Err(at(expected("the end of the Frame Time: line", token)));
                }
                let t = number(token).map_err(at)?;
                if !(t > 0.0 && t <= MAX_FRAME_TIME_S) {
                    return Err(at(ErrorKind::BadFrameTime(t)));
                }
                self.frame_time = Some(t);
            }
        }
        Ok(())
    }

    fn open_joint(&mut self, name: &str, root: bool, line: usize) -> Result<(), Failure> {
        if name == "{" || name == "}" {
            return Err((line, expected("a joint name", name)));
        }
        if self.joints.len() >= MAX_JOINTS {
            return Err((
                line,
                ErrorKind::TooLarge {
                    what: "the hierarchy's joints",
                    count: self.joints.len() + 1,
                    max: MAX_JOINTS,
                },
            ));
        }
        if self.stack.len() >= MAX_DEPTH {
            return Err((
                line,
                ErrorKind::TooLarge {
                    what: "the nesting of joints",
                    count: self.stack.len() + 1,
                    max: MAX_DEPTH,
                },
            ));
        }
        if let Some(first) = self.joints.iter().find(|j| j.name == name) {
            return Err((
                line,
                ErrorKind::DuplicateJoint {
                    name: name.chars().take(80).collect(),
                    first_line: first.line,
                },
            ));
        }
        let parent = if root {
            None
        } else {
            self.stack.last().copied()
        };
        self.joints.push(BvhJoint {
            name: name.to_owned(),
            parent,
            offset: [0.0; 3],
            channels: Vec::new(),
            first_value: self.channel_count,
            end_site: None,
            line,
        });
        self.has_offset.push(false);
        self.has_channels.push(false);
        self.stack.push(self.joints.len() - 1);
        self.expect = Expect::OpenJoint;
        Ok(())
    }

    fn close_joint(&mut self, line: usize) -> Result<(), Failure> {
        let Some(j) = self.stack.pop() else {
            return Err((line, ErrorKind::Unbalanced));
        };
        if !self.has_offset[j] {
            return Err((
                line,
                ErrorKind::MissingInJoint {
                    joint: self.joints[j].name.clone(),
                    what: "OFFSET",
                },
            ));
        }
        self.expect = if self.stack.is_empty() {
            Expect::Motion
        } else {
            Expect::InJoint
        };
        Ok(())
    }
}

/// `value` when it is within [`MAX_LENGTH_UNITS`].
fn length(value: f64, what: &str) -> Result<f64, ErrorKind> {
    if value.abs() > MAX_LENGTH_UNITS {
        return Err(ErrorKind::OutOfRange {
            what: what.to_owned(),
            value,
            max: MAX_LENGTH_UNITS,
        });
    }
    Ok(value)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    const SMALL: &str = "HIERARCHY\nROOT hip\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n  JOINT chest\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n      OFFSET 0 5 0\n    }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n1 2 3 4 5 6 7 8 9\n1 2 3 4 5 6 7 8 10\n";

    fn parse_ok(text: &str) -> Bvh {
        parse_bvh(text, Path::new("t.bvh")).unwrap()
    }

    fn error(text: &str) -> (usize, ErrorKind) {
        let e = parse_bvh(text, Path::new("t.bvh")).unwrap_err();
        assert_eq!(e.path, Path::new("t.bvh"));
        (e.line.unwrap(), e.kind)
    }

    #[test]
    fn a_small_file_parses() {
        let b = parse_ok(SMALL);
        assert_eq!(b.joints.len(), 2);
        assert_eq!(b.joints[1].name, "chest");
        assert_eq!(b.joints[1].parent, Some(0));
        assert_eq!(b.joints[1].offset, [0.0, 10.0, 0.0]);
        assert_eq!(b.joints[1].end_site, Some([0.0, 5.0, 0.0]));
        assert_eq!(b.joints[1].first_value, 6);
        assert_eq!(
            b.joints[1].channels,
            [Channel::Zrotation, Channel::Xrotation, Channel::Yrotation]
        );
        assert_eq!(b.channel_count, 9);
        assert_eq!(b.frame_count(), 2);
        assert_eq!(b.frame_time, 0.5);
        assert_eq!(b.frame(1).unwrap()[8], 10.0);
        assert_eq!(b.first_frame_line, 19);
    }

    #[test]
    fn layout_line_endings_tabs_and_case_do_not_matter() {
        let b = parse_ok(SMALL);
        let crlf = SMALL.replace('\n', "\r\n").replace("Frames: ", "Frames:\t");
        assert_eq!(parse_ok(&crlf), b);
        // Mixed CRLF and LF, one line for the whole hierarchy, lower-case keywords.
        let mixed = SMALL.replacen('\n', "\r\n", 5);
        assert_eq!(parse_ok(&mixed), b);
        let flat = "hierarchy root hip { offset 0 0 0 channels 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation joint chest { offset 0 10 0 channels 3 Zrotation Xrotation Yrotation end site { offset 0 5 0 } } }\nmotion\nframes:\t2\nframe time:\t0.5\n\n1 2 3 4 5 6 7 8 9\n\n1 2 3 4 5 6 7 8 10";
        let f = parse_ok(flat);
        assert_eq!(
            f.joints,
            b.joints
                .iter()
                .map(|j| BvhJoint {
                    line: 1,
                    ..j.clone()
                })
                .collect::<Vec<_>>()
        );
        assert_eq!(f.values, b.values);
        assert_eq!(parse_ok(&format!("\u{feff}{SMALL}")), b);
    }

    #[test]
    fn broken_files_name_the_line_and_what_was_expected() {
        let cases: Vec<(String, usize, &str)> = vec![
            (SMALL.replacen("  }\n}\n", "  }\n", 1), 15, "Unclosed"),
            (
                SMALL.replacen("}\nMOTION", "}\n}\nMOTION", 1),
                16,
                "Unbalanced",
            ),
            (
                SMALL.replace("JOINT chest", "JOINT hip"),
                6,
                "DuplicateJoint",
            ),
            (
                SMALL.replace("Frames: 2", "Frames: 3"),
                20,
                "FrameCountMismatch",
            ),
            (
                SMALL.replace("Frames: 2", "Frames: 1"),
                20,
                "FrameCountMismatch",
            ),
            (SMALL.replace("7 8 10", "7 8"), 20, "WrongValueCount"),
            (SMALL.replace("7 8 10", "7 8 10 11"), 20, "WrongValueCount"),
            (SMALL.replace("7 8 10", "7 8 nan"), 20, "NotFinite"),
            (SMALL.replace("7 8 10", "7 8 inf"), 20, "NotFinite"),
            (SMALL.replace("7 8 10", "7 8 1e400"), 20, "NotFinite"),
            (SMALL.replace("7 8 10", "7 8 x"), 20, "NotANumber"),
            (SMALL.replace("0.5", "0"), 18, "BadFrameTime"),
            (SMALL.replace("0.5", "-0.1"), 18, "BadFrameTime"),
            (
                SMALL.replace("Frames: 2", "Frames: 99999999999"),
                17,
                "TooLarge",
            ),
            (SMALL.replace("CHANNELS 3", "CHANNELS 7"), 9, "Expected"),
            (
                SMALL.replace(
                    "Zrotation Xrotation Yrotation",
                    "Zrotation Xrotation Zrotation",
                ),
                9,
                "DuplicateChannel",
            ),
            (
                SMALL.replace(
                    "Zrotation Xrotation Yrotation",
                    "Zrotation Xrotation Wrotation",
                ),
                9,
                "BadChannel",
            ),
            (
                SMALL.replace("OFFSET 0 10 0", "OFFSET 0 1e9 0"),
                8,
                "OutOfRange",
            ),
            (
                SMALL.replace("4 5 6 7 8 10", "4 5 6 7 8 1e6"),
                20,
                "OutOfRange",
            ),
            (
                SMALL.replace("    OFFSET 0 10 0\n", ""),
                13,
                "MissingInJoint",
            ),
            (SMALL.replace("MOTION", "MOTIONS"), 16, "Expected"),
            (
                SMALL.split("MOTION").next().unwrap().to_owned(),
                16,
                "Missing",
            ),
            (SMALL.replace("HIERARCHY", "HIERARCHIE"), 1, "Expected"),
            (String::new(), 1, "Missing"),
        ];
        for (text, line, kind) in cases {
            let (got_line, got) = error(&text);
            let name = format!("{got:?}");
            assert!(
                name.starts_with(kind) && got_line == line,
                "expected {kind} at {line}, got {got} at {got_line} in\n{text}"
            );
        }
    }

    #[test]
    fn nesting_and_joint_counts_are_bounded() {
        let mut deep = String::from("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n");
        for i in 0..MAX_DEPTH + 1 {
            deep.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 1 0\n"));
        }
        let (_, kind) = error(&deep);
        assert!(matches!(kind, ErrorKind::TooLarge { .. }), "{kind}");
        let mut wide = String::from("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n");
        for i in 0..MAX_JOINTS {
            wide.push_str(&format!("JOINT j{i} {{ OFFSET 0 1 0 }}\n"));
        }
        let (line, kind) = error(&wide);
        assert!(matches!(kind, ErrorKind::TooLarge { .. }), "{kind}");
        assert_eq!(line, 4 + MAX_JOINTS);
    }
}
