//! ASF skeleton files.
//!
//! Sections read: `:version`, `:name`, `:units` (`mass`, `length`, `angle deg|rad`; without the
//! section Acclaim's defaults hold: length 1, degrees), `:documentation` and `:skin` (skipped up to the next line that starts with `:`),
//! `:root` (`order`, `axis`, `position`, `orientation`; `order` is required), `:bonedata`
//! (`begin` … `end` blocks with `id`, `name`, `direction`, `length`, `axis a b c XYZ`, `dof`,
//! `limits`, whose pairs may continue on the following lines; `bodymass` and `cofmass` are
//! skipped) and `:hierarchy` (`begin`, lines `parent child child …`, `end`). `:root`,
//! `:bonedata` and `:hierarchy` are required; any other section is an error.
//!
//! # Bone order
//! Bones are stored in depth-first order of `:hierarchy` (children in the order listed), so
//! parents come before children; for CMU files this is exactly their `:bonedata` order. Every
//! bone is kept, including those without degrees of freedom.
//!
//! # The ten major joints on a CMU skeleton
//! | joint | site |
//! |---|---|
//! | pelvis | the root |
//! | neck | end of `thorax`: the base of the neck, where `lowerneck` and the clavicles start |
//! | right elbow / wrist | ends of `rhumerus` / `rradius` |
//! | left elbow / wrist | ends of `lhumerus` / `lradius` |
//! | right knee / ankle | ends of `rfemur` / `rtibia` |
//! | left knee / ankle | ends of `lfemur` / `ltibia` |
//!
//! CMU's `l` and `r` prefixes are the figure's own left and right. The hips used to turn a figure
//! to face +z are the ends of `lhipjoint` and `rhipjoint`; the head is `head` (optional). A
//! skeleton without any of the other bones named here is an error naming the missing bone.
//!
//! # Sides and drawing radii
//! A bone is on the figure's left (right) when its name is `l` (`r`) followed by a CMU limb
//! bone (`hipjoint femur tibia foot toes clavicle humerus radius wrist hand fingers thumb`);
//! every other bone (`lowerback`, `lowerneck`, …) is on the centre line. Drawing radii, metres:
//!
//! | bones | radius |
//! |---|---|
//! | `lowerback`, `upperback`, `thorax` | 0.07 |
//! | `head` (drawn as a ball) | 0.09 |
//! | `lowerneck`, `upperneck` | 0.04 |
//! | clavicles, hip joints | 0.04 |
//! | humerus, femur | 0.05 |
//! | radius, tibia | 0.04 |
//! | wrists, hands, fingers, thumbs, feet, toes | 0.025 |
//! | any other bone | 0.03 |

use super::{AcclaimError, ErrorKind, METRES_PER_INCH, last_line, strip_bom};
use glam::Vec3;
use kamae_core::joints::{JOINT_COUNT, Joint, Side};
use kamae_core::skeleton::{Axis, AxisOrder, Bone, Dof, JointSite, Root, Skeleton};
use std::collections::HashMap;
use std::path::Path;

/// The unit of the angles of an ASF file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AngleUnit {
    /// Degrees (Acclaim's default).
    Degrees,
    /// Radians.
    Radians,
}

impl AngleUnit {
    /// `value` in this unit, in radians.
    pub fn to_radians(self, value: f64) -> f64 {
        match self {
            AngleUnit::Degrees => value.to_radians(),
            AngleUnit::Radians => value,
        }
    }

    /// `radians` in this unit.
    fn radians_in_unit(self, radians: f64) -> f64 {
        match self {
            AngleUnit::Degrees => radians.to_degrees(),
            AngleUnit::Radians => radians,
        }
    }
}

/// The `:units` section of an ASF file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Units {
    /// `mass` (read and kept, unused).
    pub mass: f64,
    /// `length`: file units per inch (CMU: 0.45).
    pub length: f64,
    /// `angle`: the unit of the ASF's angles.
    pub angle: AngleUnit,
}

impl Default for Units {
    /// Acclaim's defaults: mass 1, length 1 (inches), degrees.
    fn default() -> Units {
        Units {
            mass: 1.0,
            length: 1.0,
            angle: AngleUnit::Degrees,
        }
    }
}

impl Units {
    /// Metres per file unit of length: `0.0254 / length`.
    pub fn metres_per_unit(&self) -> f64 {
        METRES_PER_INCH / self.length
    }
}

/// A joint limit of one degree of freedom, radians (rotations) or metres (`l`); either end may
/// be infinite (Acclaim's `inf`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    /// Lower bound.
    pub min: f32,
    /// Upper bound.
    pub max: f32,
}

/// A parsed ASF file.
#[derive(Clone, Debug, PartialEq)]
pub struct Asf {
    /// The skeleton, in metres and radians, bones parents first. Its name is the file's stem
    /// ("07" for `07.asf`; CMU files all say `:name VICON`), or `:name` when the path has none.
    pub skeleton: Skeleton,
    /// The file's units, needed to read its motions.
    pub units: Units,
    /// `:version`, if given.
    pub version: Option<String>,
    /// `:name`, if given.
    pub name: Option<String>,
    /// Joint limits by bone (in [`Skeleton::bones`] order) and degree of freedom; empty for a
    /// bone whose block has no `limits`.
    pub limits: Vec<Vec<Limit>>,
}

/// Bones the major joints need, with the joint and a description for errors.
const JOINT_BONES: [(Joint, &str, &str); 9] = [
    (Joint::Neck, "thorax", "the neck (its end)"),
    (Joint::RightElbow, "rhumerus", "the right elbow"),
    (Joint::RightWrist, "rradius", "the right wrist"),
    (Joint::LeftElbow, "lhumerus", "the left elbow"),
    (Joint::LeftWrist, "lradius", "the left wrist"),
    (Joint::RightKnee, "rfemur", "the right knee"),
    (Joint::RightAnkle, "rtibia", "the right ankle"),
    (Joint::LeftKnee, "lfemur", "the left knee"),
    (Joint::LeftAnkle, "ltibia", "the left ankle"),
];

/// CMU limb bone names, after the `l`/`r` prefix.
const LIMB_BONES: [&str; 12] = [
    "hipjoint", "femur", "tibia", "foot", "toes", "clavicle", "humerus", "radius", "wrist", "hand",
    "fingers", "thumb",
];

/// The side of a bone from its CMU name.
fn side_and_base(name: &str) -> (Side, &str) {
    for (prefix, side) in [('l', Side::Left), ('r', Side::Right)] {
        if let Some(base) = name.strip_prefix(prefix)
            && LIMB_BONES.contains(&base)
        {
            return (side, base);
        }
    }
    (Side::Centre, name)
}

/// Drawing radius in metres, by the table in the module documentation.
fn drawing_radius(base: &str) -> f32 {
    match base {
        "lowerback" | "upperback" | "thorax" => 0.07,
        "head" => 0.09,
        "lowerneck" | "upperneck" | "clavicle" | "hipjoint" | "radius" | "tibia" => 0.04,
        "humerus" | "femur" => 0.05,
        "wrist" | "hand" | "fingers" | "thumb" | "foot" | "toes" => 0.025,
        _ => 0.03,
    }
}

/// Largest accepted bone length, metres.
const MAX_BONE_METRES: f64 = 10.0;
/// Largest accepted root position coordinate, metres.
const MAX_POSITION_METRES: f64 = 1000.0;
/// Largest accepted magnitude of an axis or orientation angle, radians (two turns).
const MAX_AXIS_RADIANS: f64 = 4.0 * std::f64::consts::PI;
/// Accepted range of `:units length` (file units per inch).
const UNIT_LENGTH_RANGE: (f64, f64) = (1e-4, 1e4);

/// A finite number, or the error saying what is wrong with `token`.
fn number(token: &str) -> Result<f64, ErrorKind> {
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(ErrorKind::NotFinite(token.to_owned())),
        Err(_) => Err(ErrorKind::NotANumber(token.to_owned())),
    }
}

/// Exactly `N` finite numbers after keyword `what`.
fn numbers<const N: usize>(what: &str, tokens: &[&str]) -> Result<[f64; N], ErrorKind> {
    if tokens.len() != N {
        return Err(ErrorKind::WrongValueCount {
            what: what.to_owned(),
            expected: N,
            found: tokens.len(),
        });
    }
    let mut out = [0.0; N];
    for (slot, token) in out.iter_mut().zip(tokens) {
        *slot = number(token)?;
    }
    Ok(out)
}

/// `XYZ`, `zyx`, …: a permutation of the three axes.
fn axis_order(token: &str) -> Result<AxisOrder, ErrorKind> {
    let bad = || ErrorKind::BadAxisOrder(token.to_owned());
    let bytes = token.as_bytes();
    if bytes.len() != 3 {
        return Err(bad());
    }
    let mut axes = [Axis::X; 3];
    for (slot, b) in axes.iter_mut().zip(bytes) {
        *slot = match b.to_ascii_uppercase() {
            b'X' => Axis::X,
            b'Y' => Axis::Y,
            b'Z' => Axis::Z,
            _ => return Err(bad()),
        };
    }
    if axes[0] == axes[1] || axes[0] == axes[2] || axes[1] == axes[2] {
        return Err(bad());
    }
    Ok(AxisOrder(axes))
}

/// One channel name (`rx`, `TX`, `l`, …).
fn dof(token: &str) -> Result<Dof, ErrorKind> {
    Ok(match token.to_ascii_lowercase().as_str() {
        "rx" => Dof::Rx,
        "ry" => Dof::Ry,
        "rz" => Dof::Rz,
        "tx" => Dof::Tx,
        "ty" => Dof::Ty,
        "tz" => Dof::Tz,
        "l" => Dof::Length,
        _ => return Err(ErrorKind::BadDof(token.to_owned())),
    })
}

/// A list of distinct channels.
fn dof_list(tokens: &[&str]) -> Result<Vec<Dof>, ErrorKind> {
    let mut dofs = Vec::with_capacity(tokens.len().min(7));
    for token in tokens {
        let d = dof(token)?;
        if dofs.contains(&d) {
            return Err(ErrorKind::DuplicateDof((*token).to_owned()));
        }
        dofs.push(d);
    }
    Ok(dofs)
}

/// A value with the line it was read from.
#[derive(Clone, Copy, Debug)]
struct At<T> {
    value: T,
    line: usize,
}

/// An error kind with the line it belongs to (the file is named once, by the caller).
type LineError = (usize, ErrorKind);

/// A bone block as read, before units and order are applied.
#[derive(Debug, Default)]
struct RawBone<'a> {
    begin_line: usize,
    id: Option<At<i64>>,
    name: Option<At<&'a str>>,
    direction: Option<At<[f64; 3]>>,
    length: Option<At<f64>>,
    axis: Option<At<([f64; 3], AxisOrder)>>,
    dofs: Option<At<Vec<Dof>>>,
    /// Limit numbers in file order (pairs), with the line of the `limits` keyword.
    limits: Option<At<Vec<f64>>>,
}

/// Which section the parser is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Section {
    /// Before the first section keyword.
    Start,
    /// `:version` and `:name` take their value on their own line.
    SingleLine,
    Units,
    /// `:documentation`, `:skin`: contents ignored.
    Skipped,
    Root,
    Bonedata,
    Hierarchy,
}

/// Sets `slot` once; a second time is an error.
fn set_once<T>(slot: &mut Option<T>, value: T, keyword: &str) -> Result<(), ErrorKind> {
    if slot.is_some() {
        return Err(ErrorKind::DuplicateKeyword(keyword.to_owned()));
    }
    *slot = Some(value);
    Ok(())
}

/// The parser's state, kept apart from the file's lines so that helpers can borrow it.
#[derive(Default)]
struct State<'a> {
    version: Option<String>,
    name: Option<String>,
    mass: Option<f64>,
    unit_length: Option<f64>,
    angle: Option<AngleUnit>,
    root_order: Option<At<Vec<Dof>>>,
    root_axis: Option<AxisOrder>,
    root_position: Option<At<[f64; 3]>>,
    root_orientation: Option<At<[f64; 3]>>,
    /// Lines of the section keywords seen, by name.
    sections: HashMap<String, usize>,
    bones: Vec<RawBone<'a>>,
    bone_index: HashMap<&'a str, usize>,
    bone_ids: HashMap<i64, usize>,
    /// The open bone block.
    block: Option<RawBone<'a>>,
    /// Whether the last keyword line of the open block was `limits` (so `(` lines continue it).
    in_limits: bool,
    /// Hierarchy: line of `begin` once open, and whether `end` was seen.
    hierarchy_begin: Option<usize>,
    hierarchy_end: bool,
    /// Hierarchy lines: parent and children.
    links: Vec<At<Vec<&'a str>>>,
}

/// Parses an ASF file's text. `path` is only used to name the file in errors and, by its stem,
/// the skeleton.
pub fn parse_asf(text: &str, path: &Path) -> Result<Asf, AcclaimError> {
    let text = strip_bom(text);
    let mut state = State::default();
    let mut section = Section::Start;
    let mut tokens: Vec<&str> = Vec::new();
    for (index, raw_line) in text.split('\n').enumerate() {
        let line = index + 1;
        let content = strip_comment(raw_line);
        tokens.clear();
        tokens.extend(content.split_ascii_whitespace());
        let Some(&first) = tokens.first() else {
            continue;
        };
        let at = |kind| AcclaimError::new(path, line, kind);
        if first.starts_with(':') {
            state.close_open_blocks(first).map_err(at)?;
            section = state.start_section(first, &tokens[1..], line).map_err(at)?;
            continue;
        }
        match section {
            Section::Start | Section::SingleLine => {
                return Err(at(ErrorKind::Expected {
                    expected: "a section keyword such as :units",
                    found: first.into(),
                }));
            }
            Section::Skipped => {}
            Section::Units => state.units_line(&tokens).map_err(at)?,
            Section::Root => state.root_line(&tokens, line).map_err(at)?,
            Section::Bonedata => state
                .bonedata_line(&tokens, line)
                .map_err(|(line, kind)| AcclaimError::new(path, line, kind))?,
            Section::Hierarchy => state.hierarchy_line(&tokens, line).map_err(at)?,
        }
    }
    let end = last_line(text);
    state
        .close_open_blocks("end of file")
        .map_err(|kind| AcclaimError::new(path, end, kind))?;
    state.finish(path, end)
}

impl<'a> State<'a> {
    /// A new section begins (or the file ends): an open bone block or hierarchy is an error.
    fn close_open_blocks(&mut self, found: &str) -> Result<(), ErrorKind> {
        if self.block.is_some() {
            return Err(ErrorKind::Expected {
                expected: "`end` closing the bone block",
                found: found.into(),
            });
        }
        if self.hierarchy_begin.is_some() && !self.hierarchy_end {
            return Err(ErrorKind::Expected {
                expected: "`end` closing :hierarchy",
                found: found.into(),
            });
        }
        Ok(())
    }

    fn start_section(
        &mut self,
        keyword: &str,
        rest: &[&str],
        line: usize,
    ) -> Result<Section, ErrorKind> {
        let lower = keyword.to_ascii_lowercase();
        let section = match lower.as_str() {
            ":version" | ":name" => Section::SingleLine,
            ":units" => Section::Units,
            ":documentation" | ":skin" => Section::Skipped,
            ":root" => Section::Root,
            ":bonedata" => Section::Bonedata,
            ":hierarchy" => Section::Hierarchy,
            _ => return Err(ErrorKind::UnknownSection(keyword.to_owned())),
        };
        if self.sections.insert(lower.clone(), line).is_some() {
            return Err(ErrorKind::DuplicateSection(keyword.to_owned()));
        }
        match lower.as_str() {
            ":version" => self.version = Some(rest.join(" ")),
            ":name" => self.name = Some(rest.join(" ")),
            // Documentation text may start on the keyword's line.
            ":documentation" | ":skin" => {}
            _ => {
                if let Some(&extra) = rest.first() {
                    return Err(ErrorKind::Expected {
                        expected: "the end of the line",
                        found: extra.into(),
                    });
                }
            }
        }
        Ok(section)
    }

    fn units_line(&mut self, tokens: &[&str]) -> Result<(), ErrorKind> {
        let (keyword, rest) = (tokens[0], &tokens[1..]);
        match keyword {
            "mass" => {
                let [mass] = numbers::<1>(keyword, rest)?;
                if mass < 0.0 {
                    return Err(out_of_range(
                        "the mass unit".into(),
                        mass,
                        0.0,
                        f64::INFINITY,
                    ));
                }
                set_once(&mut self.mass, mass, keyword)
            }
            "length" => {
                let [length] = numbers::<1>(keyword, rest)?;
                let (min, max) = UNIT_LENGTH_RANGE;
                if !(min..=max).contains(&length) {
                    return Err(out_of_range("the length unit".into(), length, min, max));
                }
                set_once(&mut self.unit_length, length, keyword)
            }
            "angle" => {
                let [unit] = rest else {
                    return Err(ErrorKind::WrongValueCount {
                        what: "angle".into(),
                        expected: 1,
                        found: rest.len(),
                    });
                };
                let angle = match unit.to_ascii_lowercase().as_str() {
                    "deg" | "degree" | "degrees" => AngleUnit::Degrees,
                    "rad" | "radian" | "radians" => AngleUnit::Radians,
                    _ => {
                        return Err(ErrorKind::Expected {
                            expected: "`deg` or `rad`",
                            found: (*unit).into(),
                        });
                    }
                };
                set_once(&mut self.angle, angle, keyword)
            }
            _ => Err(ErrorKind::UnknownKeyword {
                keyword: keyword.into(),
                context: ":units",
            }),
        }
    }

    fn root_line(&mut self, tokens: &[&str], line: usize) -> Result<(), ErrorKind> {
        let (keyword, rest) = (tokens[0], &tokens[1..]);
        match keyword {
            "order" => {
                let order = dof_list(rest)?;
                if let Some(&bad) = order.iter().find(|d| **d == Dof::Length) {
                    return Err(ErrorKind::UnsupportedDof {
                        dof: format!("{bad:?}"),
                        owner: "the root".into(),
                    });
                }
                set_once(&mut self.root_order, At { value: order, line }, keyword)
            }
            "axis" => {
                let [order] = rest else {
                    return Err(ErrorKind::WrongValueCount {
                        what: "axis".into(),
                        expected: 1,
                        found: rest.len(),
                    });
                };
                set_once(&mut self.root_axis, axis_order(order)?, keyword)
            }
            "position" => set_once(
                &mut self.root_position,
                At {
                    value: numbers::<3>(keyword, rest)?,
                    line,
                },
                keyword,
            ),
            "orientation" => set_once(
                &mut self.root_orientation,
                At {
                    value: numbers::<3>(keyword, rest)?,
                    line,
                },
                keyword,
            ),
            _ => Err(ErrorKind::UnknownKeyword {
                keyword: keyword.into(),
                context: ":root",
            }),
        }
    }

    /// A line of `:bonedata`; errors carry their line, which for a finished block may be an
    /// earlier line of the block.
    fn bonedata_line(&mut self, tokens: &[&'a str], line: usize) -> Result<(), LineError> {
        if tokens[0] == "end" && self.block.is_some() {
            self.in_limits = false;
            if let Some(&extra) = tokens.get(1) {
                let kind = ErrorKind::Expected {
                    expected: "the end of the line",
                    found: extra.into(),
                };
                return Err((line, kind));
            }
            let block = self.block.take().unwrap_or_default();
            return self.end_block(block, line);
        }
        self.bonedata_keyword(tokens, line)
            .map_err(|kind| (line, kind))
    }

    fn bonedata_keyword(&mut self, tokens: &[&'a str], line: usize) -> Result<(), ErrorKind> {
        let (keyword, rest) = (tokens[0], &tokens[1..]);
        let Some(block) = self.block.as_mut() else {
            if keyword == "begin" && rest.is_empty() {
                self.block = Some(RawBone {
                    begin_line: line,
                    ..RawBone::default()
                });
                return Ok(());
            }
            return Err(ErrorKind::Expected {
                expected: "`begin` of a bone block",
                found: keyword.into(),
            });
        };
        if keyword.starts_with('(') && self.in_limits {
            // A continuation line of `limits`.
            if let Some(limits) = block.limits.as_mut() {
                limit_numbers(tokens, &mut limits.value)?;
            }
            return Ok(());
        }
        self.in_limits = false;
        match keyword {
            "begin" => Err(ErrorKind::Expected {
                expected: "`end` closing the bone block",
                found: keyword.into(),
            }),
            "id" => {
                let [id] = rest else {
                    return Err(ErrorKind::WrongValueCount {
                        what: "id".into(),
                        expected: 1,
                        found: rest.len(),
                    });
                };
                let id = id
                    .parse::<i64>()
                    .map_err(|_| ErrorKind::NotANumber((*id).into()))?;
                set_once(&mut block.id, At { value: id, line }, keyword)
            }
            "name" => {
                let [name] = rest else {
                    return Err(ErrorKind::WrongValueCount {
                        what: "name".into(),
                        expected: 1,
                        found: rest.len(),
                    });
                };
                set_once(&mut block.name, At { value: *name, line }, keyword)
            }
            "direction" => set_once(
                &mut block.direction,
                At {
                    value: numbers::<3>(keyword, rest)?,
                    line,
                },
                keyword,
            ),
            "length" => {
                let [length] = numbers::<1>(keyword, rest)?;
                set_once(
                    &mut block.length,
                    At {
                        value: length,
                        line,
                    },
                    keyword,
                )
            }
            "axis" => {
                let Some((order, angles)) = rest.split_last().filter(|_| rest.len() == 4) else {
                    return Err(ErrorKind::WrongValueCount {
                        what: "axis (three angles and an order)".into(),
                        expected: 4,
                        found: rest.len(),
                    });
                };
                let angles = numbers::<3>(keyword, angles)?;
                set_once(
                    &mut block.axis,
                    At {
                        value: (angles, axis_order(order)?),
                        line,
                    },
                    keyword,
                )
            }
            "dof" => {
                let dofs = dof_list(rest)?;
                // Kamae's forward kinematics moves bones only by rotation (and length).
                if let Some(bad) = dofs
                    .iter()
                    .position(|d| matches!(d, Dof::Tx | Dof::Ty | Dof::Tz))
                {
                    let owner = block
                        .name
                        .map_or("a bone".into(), |n| format!("bone `{}`", n.value));
                    return Err(ErrorKind::UnsupportedDof {
                        dof: rest[bad].into(),
                        owner,
                    });
                }
                set_once(&mut block.dofs, At { value: dofs, line }, keyword)
            }
            "limits" => {
                let mut values = Vec::new();
                limit_numbers(rest, &mut values)?;
                set_once(
                    &mut block.limits,
                    At {
                        value: values,
                        line,
                    },
                    keyword,
                )?;
                self.in_limits = true;
                Ok(())
            }
            // Acclaim's mass properties: not needed to pose or draw a figure.
            "bodymass" | "cofmass" => Ok(()),
            _ => Err(ErrorKind::UnknownKeyword {
                keyword: keyword.into(),
                context: "a bone block",
            }),
        }
    }

    /// A bone block is complete (its `end` is at `line`): check it and file it.
    fn end_block(&mut self, block: RawBone<'a>, line: usize) -> Result<(), LineError> {
        let Some(name) = block.name else {
            return Err((line, ErrorKind::Missing("`name` in the bone block")));
        };
        if block.direction.is_none() {
            return Err((line, ErrorKind::Missing("`direction` in the bone block")));
        }
        if block.length.is_none() {
            return Err((line, ErrorKind::Missing("`length` in the bone block")));
        }
        if block.axis.is_none() {
            return Err((line, ErrorKind::Missing("`axis` in the bone block")));
        }
        let dof_count = block.dofs.as_ref().map_or(0, |d| d.value.len());
        if let Some(limits) = &block.limits
            && limits.value.len() != 2 * dof_count
        {
            let kind = ErrorKind::WrongValueCount {
                what: "limits (a pair per degree of freedom)".into(),
                expected: 2 * dof_count,
                found: limits.value.len(),
            };
            return Err((limits.line, kind));
        }
        // AMC files call the root `root`, so no bone may take the name.
        if name.value == "root" || self.bone_index.contains_key(name.value) {
            return Err((name.line, ErrorKind::DuplicateBone(name.value.into())));
        }
        if let Some(id) = block.id
            && self.bone_ids.insert(id.value, self.bones.len()).is_some()
        {
            return Err((id.line, ErrorKind::DuplicateId(id.value)));
        }
        self.bone_index.insert(name.value, self.bones.len());
        self.bones.push(block);
        Ok(())
    }

    fn hierarchy_line(&mut self, tokens: &[&'a str], line: usize) -> Result<(), ErrorKind> {
        let keyword = tokens[0];
        if self.hierarchy_end {
            return Err(ErrorKind::Expected {
                expected: "a section keyword after :hierarchy's `end`",
                found: keyword.into(),
            });
        }
        if self.hierarchy_begin.is_none() {
            if keyword == "begin" && tokens.len() == 1 {
                self.hierarchy_begin = Some(line);
                return Ok(());
            }
            return Err(ErrorKind::Expected {
                expected: "`begin`",
                found: keyword.into(),
            });
        }
        if keyword == "end" && tokens.len() == 1 {
            self.hierarchy_end = true;
            return Ok(());
        }
        if tokens.len() < 2 {
            return Err(ErrorKind::Expected {
                expected: "a parent followed by its children",
                found: keyword.into(),
            });
        }
        self.links.push(At {
            value: tokens.to_vec(),
            line,
        });
        Ok(())
    }

    /// The end of the file: units, root, bone order, bones and joint sites make the skeleton.
    /// Each step's error carries its line; the file is named here.
    fn finish(self, path: &Path, end: usize) -> Result<Asf, AcclaimError> {
        let at = |(line, kind): LineError| AcclaimError::new(path, line, kind);
        let lines = self.section_lines(end).map_err(at)?;
        let units = self.units();
        let root = self.root(lines.root, &units).map_err(at)?;
        let hierarchy = self.hierarchy(lines.bonedata).map_err(at)?;
        let order = self.depth_first_order(&hierarchy).map_err(at)?;
        let converted = self.convert_bones(&hierarchy, &order, &units).map_err(at)?;
        let sites = joint_sites(&converted.bones, lines.bonedata).map_err(at)?;
        let skeleton = Skeleton {
            name: self.skeleton_name(path),
            root,
            bones: converted.bones,
            major: sites.major,
            hips: sites.hips,
            head: sites.head,
        };
        skeleton
            .validate()
            .map_err(|e| at((lines.hierarchy, ErrorKind::InvalidSkeleton(e))))?;
        Ok(Asf {
            skeleton,
            units,
            version: self.version,
            name: self.name,
            limits: converted.limits,
        })
    }

    /// The lines of the three required sections; each missing one is an error at the end of
    /// the file, and a `:hierarchy` without `begin` one at its keyword.
    fn section_lines(&self, end: usize) -> Result<SectionLines, LineError> {
        let require = |name: &str, what: &'static str| {
            self.sections
                .get(name)
                .copied()
                .ok_or((end, ErrorKind::Missing(what)))
        };
        let lines = SectionLines {
            root: require(":root", "the :root section")?,
            bonedata: require(":bonedata", "the :bonedata section")?,
            hierarchy: require(":hierarchy", "the :hierarchy section")?,
        };
        if self.hierarchy_begin.is_none() {
            return Err((
                lines.hierarchy,
                ErrorKind::Missing("`begin` … `end` in :hierarchy"),
            ));
        }
        Ok(lines)
    }

    /// The units the file gave, Acclaim's defaults for the others.
    fn units(&self) -> Units {
        Units {
            mass: self.mass.unwrap_or(1.0),
            length: self.unit_length.unwrap_or(1.0),
            angle: self.angle.unwrap_or(AngleUnit::Degrees),
        }
    }

    /// The root in metres and radians; `order` is required, position and orientation default
    /// to zero.
    fn root(&self, root_line: usize, units: &Units) -> Result<Root, LineError> {
        let Some(order) = &self.root_order else {
            return Err((root_line, ErrorKind::Missing("`order` in :root")));
        };
        let mpu = units.metres_per_unit();
        let position = self.root_position.unwrap_or(At {
            value: [0.0; 3],
            line: root_line,
        });
        let max = MAX_POSITION_METRES / mpu;
        if let Some(&v) = position.value.iter().find(|v| v.abs() > max) {
            return Err((
                position.line,
                out_of_range("a root position coordinate".into(), v, -max, max),
            ));
        }
        Ok(Root {
            order: order.value.clone(),
            axis: self.root_axis.unwrap_or(AxisOrder::XYZ),
            position: Vec3::from_array(position.value.map(|v| (v * mpu) as f32)),
            orientation: units.checked_angles(
                "a root orientation angle".into(),
                self.root_orientation.unwrap_or(At {
                    value: [0.0; 3],
                    line: root_line,
                }),
            )?,
        })
    }

    /// Parents and children from the `:hierarchy` lines. A bone may have one parent; the root
    /// none.
    fn hierarchy(&self, bonedata_line: usize) -> Result<Hierarchy, LineError> {
        let n = self.bones.len();
        if n > usize::from(u16::MAX) {
            return Err((bonedata_line, ErrorKind::TooManyBones(n)));
        }
        let lookup = |name: &str, line: usize| {
            self.bone_index
                .get(name)
                .copied()
                .ok_or_else(|| (line, ErrorKind::UnknownBone(name.into())))
        };
        let mut parent: Vec<Option<usize>> = vec![None; n];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); n + 1];
        for link in &self.links {
            let (first, rest) = link.value.split_first().unwrap_or((&"", &[]));
            let p = if *first == "root" {
                n
            } else {
                lookup(first, link.line)?
            };
            for child in rest {
                if *child == "root" {
                    let kind = ErrorKind::Expected {
                        expected: "a child bone (the root has no parent)",
                        found: "root".into(),
                    };
                    return Err((link.line, kind));
                }
                let c = lookup(child, link.line)?;
                if let Some(first) = parent[c] {
                    let kind = ErrorKind::DuplicateParent {
                        bone: (*child).into(),
                        first: self.bone_name(first).into(),
                        second: self.bone_name(p).into(),
                    };
                    return Err((link.line, kind));
                }
                parent[c] = Some(p);
                children[p].push(c);
            }
        }
        Ok(Hierarchy { parent, children })
    }

    /// The bones in depth-first order from the root; a bone the root does not reach is an
    /// error at its name.
    fn depth_first_order(&self, hierarchy: &Hierarchy) -> Result<BoneOrder, LineError> {
        // Every bone has at most one parent, so each bone reachable from the root is met
        // exactly once and bones in cycles are never met.
        let n = self.bones.len();
        let mut order = Vec::with_capacity(n);
        let mut stack = vec![n];
        while let Some(i) = stack.pop() {
            if i != n {
                order.push(i);
            }
            stack.extend(hierarchy.children[i].iter().rev());
        }
        let mut new_index = vec![usize::MAX; n];
        for (new, &old) in order.iter().enumerate() {
            new_index[old] = new;
        }
        if let Some(lost) = (0..n).find(|&i| new_index[i] == usize::MAX) {
            let line = self.bones[lost]
                .name
                .map_or(self.bones[lost].begin_line, |n| n.line);
            return Err((line, ErrorKind::NotInHierarchy(self.bone_name(lost).into())));
        }
        Ok(BoneOrder { order, new_index })
    }

    /// Every bone in depth-first order, in metres and radians, with its limits.
    fn convert_bones(
        &self,
        hierarchy: &Hierarchy,
        order: &BoneOrder,
        units: &Units,
    ) -> Result<ConvertedBones, LineError> {
        let n = self.bones.len();
        let mut bones = Vec::with_capacity(n);
        let mut limits = Vec::with_capacity(n);
        for &old in &order.order {
            let raw = &self.bones[old];
            let parent = hierarchy.parent[old]
                .filter(|&p| p != n)
                .map(|p| order.new_index[p] as u16);
            let mut bone = convert_bone(raw, parent, units)?;
            let bone_limits = convert_limits(raw, &bone.dofs, units)?;
            bone.limits = bone_limits.iter().map(|l| [l.min, l.max]).collect();
            limits.push(bone_limits);
            bones.push(bone);
        }
        Ok(ConvertedBones { bones, limits })
    }

    /// The name of bone `i` in file order: "?" for a block without one, "root" for the index
    /// that stands for the root.
    fn bone_name(&self, i: usize) -> &'a str {
        self.bones
            .get(i)
            .map_or("root", |b| b.name.map_or("?", |n| n.value))
    }

    /// The skeleton's name: the file's stem, else `:name`, else "skeleton".
    fn skeleton_name(&self, path: &Path) -> String {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .filter(|s| !s.is_empty())
            .or_else(|| self.name.clone())
            .unwrap_or_else(|| "skeleton".into())
    }
}

/// The lines of the keywords of the three required sections.
struct SectionLines {
    root: usize,
    bonedata: usize,
    hierarchy: usize,
}

/// The tree of `:hierarchy`, by bone index in file order; index `bones.len()` stands for the
/// root.
struct Hierarchy {
    /// Each bone's parent (`None` when no line names one).
    parent: Vec<Option<usize>>,
    /// Each bone's children, and the root's at the end, in the order listed.
    children: Vec<Vec<usize>>,
}

/// The depth-first bone order, both ways.
struct BoneOrder {
    /// File indices in depth-first order: `order[new] = old`.
    order: Vec<usize>,
    /// Depth-first index of each bone in file order: `new_index[old] = new`.
    new_index: Vec<usize>,
}

/// The bones in metres and radians, in depth-first order, with their limits.
struct ConvertedBones {
    bones: Vec<Bone>,
    limits: Vec<Vec<Limit>>,
}

/// Where the skeleton's major joints, hips and head are.
struct JointSites {
    major: [JointSite; JOINT_COUNT],
    hips: Option<[u16; 2]>,
    head: Option<u16>,
}

impl Units {
    /// Three angles in the file's unit, in radians; past [`MAX_AXIS_RADIANS`] is an error at
    /// their line, naming `what`.
    fn checked_angles(&self, what: String, at: At<[f64; 3]>) -> Result<[f32; 3], LineError> {
        let max = self.angle.radians_in_unit(MAX_AXIS_RADIANS);
        let mut out = [0.0; 3];
        for (slot, &v) in out.iter_mut().zip(&at.value) {
            if v.abs() > max {
                return Err((at.line, out_of_range(what, v, -max, max)));
            }
            *slot = self.angle.to_radians(v) as f32;
        }
        Ok(out)
    }
}

/// One bone block in metres and radians, its direction normalised, with `parent` (its index in
/// depth-first order, `None` under the root).
fn convert_bone(raw: &RawBone<'_>, parent: Option<u16>, units: &Units) -> Result<Bone, LineError> {
    let (Some(name), Some(direction), Some(length), Some(axis)) =
        (raw.name, raw.direction, raw.length, raw.axis)
    else {
        // end_block only files complete blocks.
        return Err((
            raw.begin_line,
            ErrorKind::Missing("a field of the bone block"),
        ));
    };
    let mpu = units.metres_per_unit();
    let dofs = raw.dofs.as_ref().map_or_else(Vec::new, |d| d.value.clone());
    let norm = direction.value.iter().map(|v| v * v).sum::<f64>().sqrt();
    // Zero cannot be normalised; past 1e12 the squares may overflow to infinity.
    let (min, max) = (1e-9, 1e12);
    if !(min..=max).contains(&norm) {
        let what = format!("the length of the direction of `{}`", name.value);
        let kind = out_of_range(what, norm, min, max);
        return Err((direction.line, kind));
    }
    let max = MAX_BONE_METRES / mpu;
    if !(0.0..=max).contains(&length.value) {
        return Err((
            length.line,
            out_of_range(
                format!("the length of `{}`", name.value),
                length.value,
                0.0,
                max,
            ),
        ));
    }
    let axis_angles = units.checked_angles(
        format!("an axis angle of `{}`", name.value),
        At {
            value: axis.value.0,
            line: axis.line,
        },
    )?;
    let (side, base) = side_and_base(name.value);
    Ok(Bone {
        name: name.value.to_owned(),
        parent,
        direction: Vec3::from_array(direction.value.map(|v| (v / norm) as f32)),
        length: (length.value * mpu) as f32,
        axis: axis_angles,
        axis_order: axis.value.1,
        dofs,
        side,
        radius: drawing_radius(base),
        limits: Vec::new(),
    })
}

/// A bone's limits, one per degree of freedom, in radians (rotations) or metres; empty when
/// its block has no `limits`.
fn convert_limits(raw: &RawBone<'_>, dofs: &[Dof], units: &Units) -> Result<Vec<Limit>, LineError> {
    let Some(at) = &raw.limits else {
        return Ok(Vec::new());
    };
    let mpu = units.metres_per_unit();
    let mut out = Vec::with_capacity(dofs.len());
    for (pair, dof) in at.value.chunks_exact(2).zip(dofs) {
        let (min, max) = (pair[0], pair[1]);
        if min > max {
            return Err((at.line, ErrorKind::BadLimit { min, max }));
        }
        let convert = |v: f64| {
            if dof.is_rotation() {
                units.angle.to_radians(v)
            } else {
                v * mpu
            }
        };
        out.push(Limit {
            min: convert(min) as f32,
            max: convert(max) as f32,
        });
    }
    Ok(out)
}

/// The sites of the ten major joints, the hips and the head, by bone name; a missing bone is
/// an error at `:bonedata`, naming the bone and what it is for.
fn joint_sites(bones: &[Bone], bonedata_line: usize) -> Result<JointSites, LineError> {
    let find = |name: &str| bones.iter().position(|b| b.name == name).map(|i| i as u16);
    let mut major = [JointSite::Root; JOINT_COUNT];
    for (joint, bone, purpose) in JOINT_BONES {
        let index =
            find(bone).ok_or((bonedata_line, ErrorKind::MissingJointBone { bone, purpose }))?;
        major[joint.index()] = JointSite::BoneEnd(index);
    }
    let hip = |bone: &'static str| {
        find(bone).ok_or((
            bonedata_line,
            ErrorKind::MissingJointBone {
                bone,
                purpose: "the hips",
            },
        ))
    };
    let hips = Some([hip("lhipjoint")?, hip("rhipjoint")?]);
    Ok(JointSites {
        major,
        hips,
        head: find("head"),
    })
}

/// The numbers of a `limits` line: pairs in parentheses, `inf` allowed, NaN not.
fn limit_numbers(tokens: &[&str], out: &mut Vec<f64>) -> Result<(), ErrorKind> {
    for token in tokens {
        for piece in token.split(['(', ')', ',']).filter(|p| !p.is_empty()) {
            match piece.parse::<f64>() {
                Ok(v) if !v.is_nan() => out.push(v),
                Ok(_) => return Err(ErrorKind::NotFinite(piece.into())),
                Err(_) => return Err(ErrorKind::NotANumber(piece.into())),
            }
        }
    }
    Ok(())
}

fn out_of_range(what: String, value: f64, min: f64, max: f64) -> ErrorKind {
    ErrorKind::OutOfRange {
        what,
        value,
        min,
        max,
    }
}

/// The line without its comment: `#` at the start of the line or after a blank starts one. A
/// `#` inside a token is left for the token's own parsing to reject (`-1.#IND` is not a number).
fn strip_comment(line: &str) -> &str {
    let bytes = line.as_bytes();
    let start = bytes
        .iter()
        .enumerate()
        .find(|&(i, &b)| b == b'#' && (i == 0 || bytes[i - 1].is_ascii_whitespace()))
        .map_or(line.len(), |(i, _)| i);
    line.get(..start).unwrap_or(line)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::super::fixtures::{MINI_ASF, mini};
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    fn close(a: Vec3, b: Vec3) -> bool {
        a.abs_diff_eq(b, 1e-5)
    }

    #[test]
    fn bones_come_parents_first_in_depth_first_hierarchy_order() {
        let asf = mini();
        let s = &asf.skeleton;
        let names: Vec<&str> = s.bones.iter().map(|b| b.name.as_str()).collect();
        // The file lists lradius before lhumerus and the `lhumerus lradius` link first.
        let expected = [
            "lhipjoint",
            "lfemur",
            "ltibia",
            "rhipjoint",
            "rfemur",
            "rtibia",
            "thorax",
            "head",
            "lhumerus",
            "lradius",
            "rhumerus",
            "rradius",
        ];
        assert_eq!(names, expected);
        let parents: Vec<Option<u16>> = s.bones.iter().map(|b| b.parent).collect();
        let expected = [
            None,
            Some(0),
            Some(1),
            None,
            Some(3),
            Some(4),
            None,
            Some(6),
            Some(6),
            Some(8),
            Some(6),
            Some(10),
        ];
        assert_eq!(parents, expected);
        assert_eq!(s.channel_count(), 24);
    }

    #[test]
    fn mini_skeleton_is_in_metres_and_radians_with_its_joints_mapped() {
        let asf = mini();
        let s = &asf.skeleton;
        assert_eq!(s.name, "mini");
        assert_eq!(asf.name.as_deref(), Some("MINI"));
        assert_eq!(asf.version.as_deref(), Some("1.10"));
        assert_eq!(
            asf.units,
            Units {
                mass: 1.0,
                length: 0.0254,
                angle: AngleUnit::Degrees
            }
        );
        assert_eq!(
            s.root.order,
            [Dof::Tx, Dof::Ty, Dof::Tz, Dof::Rx, Dof::Ry, Dof::Rz]
        );
        assert!(close(s.root.position, Vec3::new(0.0, 1.0, 0.0)));
        let bone = |name: &str| s.bones.iter().find(|b| b.name == name).unwrap();
        let lfemur = bone("lfemur");
        assert!((lfemur.length - 0.4).abs() < 1e-6);
        assert_eq!(lfemur.axis, [0.0, 0.0, FRAC_PI_2]);
        assert_eq!(lfemur.dofs, [Dof::Rx, Dof::Ry]);
        assert_eq!(lfemur.side, Side::Left);
        assert_eq!(lfemur.radius, 0.05);
        assert_eq!(bone("rfemur").axis, [FRAC_PI_2, 0.0, 0.0]);
        // `direction 0 2 0` is normalised; `axis 0 0 0 ZYX` keeps its order.
        let head = bone("head");
        assert_eq!(head.direction, Vec3::Y);
        assert_eq!(head.axis_order, AxisOrder([Axis::Z, Axis::Y, Axis::X]));
        assert_eq!((head.side, head.radius), (Side::Centre, 0.09));
        assert_eq!(
            (bone("thorax").side, bone("thorax").radius),
            (Side::Centre, 0.07)
        );
        assert_eq!(
            (bone("rradius").side, bone("rradius").radius),
            (Side::Right, 0.04)
        );
        assert_eq!(bone("rhipjoint").radius, 0.04);
        // Sites: the ends of thorax, the arm and leg bones; hips and head by name.
        let index = |name: &str| s.bones.iter().position(|b| b.name == name).unwrap() as u16;
        let end = |name| JointSite::BoneEnd(index(name));
        assert_eq!(
            s.major,
            [
                JointSite::Root,
                end("thorax"),
                end("rhumerus"),
                end("rradius"),
                end("lhumerus"),
                end("lradius"),
                end("rfemur"),
                end("rtibia"),
                end("lfemur"),
                end("ltibia"),
            ]
        );
        assert_eq!(s.hips, Some([index("lhipjoint"), index("rhipjoint")]));
        assert_eq!(s.head, Some(index("head")));
        // Limits in radians, continuation lines included; none for a bone without `limits`.
        let l = &asf.limits[index("rfemur") as usize];
        assert_eq!(l.len(), 3);
        assert!(
            (l[2].min - (-60f32).to_radians()).abs() < 1e-6
                && (l[2].max - 70f32.to_radians()).abs() < 1e-6
        );
        assert!(asf.limits[index("rtibia") as usize].is_empty());
    }

    #[test]
    fn rest_pose_joints_are_where_the_file_puts_them() {
        let s = mini().skeleton;
        let posed = s.pose(&[]);
        let j = s.major_joints(&posed);
        let at = |joint: Joint| j[joint.index()];
        assert!(close(at(Joint::Pelvis), Vec3::new(0.0, 1.0, 0.0)));
        assert!(close(at(Joint::Neck), Vec3::new(0.0, 1.5, 0.0)));
        assert!(close(at(Joint::LeftElbow), Vec3::new(0.3, 1.5, 0.0)));
        assert!(close(at(Joint::LeftWrist), Vec3::new(0.55, 1.5, 0.0)));
        assert!(close(at(Joint::RightWrist), Vec3::new(-0.55, 1.5, 0.0)));
        assert!(close(at(Joint::LeftKnee), Vec3::new(0.1, 0.6, 0.0)));
        assert!(close(at(Joint::RightAnkle), Vec3::new(-0.1, 0.2, 0.0)));
        // Left is +x, so the figure faces +z already.
        assert!(s.facing_yaw(&posed).abs() < 1e-6);
    }

    #[test]
    fn radians_file_gives_the_same_skeleton_as_degrees() {
        let deg = mini();
        let rad = parse_asf(
            include_str!("../../tests/fixtures/mini_rad.asf"),
            Path::new("mini.asf"),
        )
        .unwrap();
        assert_eq!(rad.units.angle, AngleUnit::Radians);
        for (a, b) in deg.skeleton.bones.iter().zip(&rad.skeleton.bones) {
            for k in 0..3 {
                assert!((a.axis[k] - b.axis[k]).abs() < 1e-6, "{}", a.name);
            }
        }
        for (a, b) in deg.limits.iter().flatten().zip(rad.limits.iter().flatten()) {
            assert!((a.min - b.min).abs() < 1e-6 && (a.max - b.max).abs() < 1e-6);
        }
        assert_eq!(
            deg.limits.iter().flatten().count(),
            rad.limits.iter().flatten().count()
        );
    }

    #[test]
    fn crlf_tabs_runs_of_blanks_and_a_byte_order_mark_change_nothing() {
        let lf = mini();
        let crlf = MINI_ASF.replace('\n', "\r\n").replace("     ", "\t  \t");
        assert_eq!(parse_asf(&crlf, Path::new("mini.asf")).unwrap(), lf);
        let bom = format!("\u{feff}{MINI_ASF}");
        assert_eq!(parse_asf(&bom, Path::new("mini.asf")).unwrap(), lf);
    }

    #[test]
    fn lengths_and_root_position_scale_by_the_length_unit() {
        // CMU's `length 0.45`: metres = value / 0.45 * 0.0254.
        let text = MINI_ASF.replace("  length 0.0254", "  length 0.45");
        let asf = parse_asf(&text, Path::new("mini.asf")).unwrap();
        let thorax = asf
            .skeleton
            .bones
            .iter()
            .find(|b| b.name == "thorax")
            .unwrap();
        // 0.5 / 0.45 * 0.0254 = 0.028222…
        assert!(
            (thorax.length - 0.028_222_22).abs() < 1e-7,
            "{}",
            thorax.length
        );
        // Root position y = 1 / 0.45 * 0.0254 = 0.056444…
        assert!((asf.skeleton.root.position.y - 0.056_444_44).abs() < 1e-7);
        assert!((asf.units.metres_per_unit() - 0.0254 / 0.45).abs() < 1e-12);
    }

    #[test]
    fn the_default_units_are_inches_and_degrees() {
        let i = MINI_ASF.find(":units").unwrap();
        let j = MINI_ASF.find(":documentation").unwrap();
        let text = format!("{}{}", &MINI_ASF[..i], &MINI_ASF[j..]);
        let asf = parse_asf(&text, Path::new("mini.asf")).unwrap();
        assert_eq!(asf.units, Units::default());
        let thorax = asf
            .skeleton
            .bones
            .iter()
            .find(|b| b.name == "thorax")
            .unwrap();
        assert!((thorax.length - 0.5 * 0.0254).abs() < 1e-7);
    }

    #[test]
    fn sides_come_from_cmu_limb_names_only() {
        for (name, side) in [
            ("lowerback", Side::Centre),
            ("lowerneck", Side::Centre),
            ("root", Side::Centre),
            ("rhipjoint", Side::Right),
            ("lthumb", Side::Left),
            ("rfingers", Side::Right),
            ("lfoot", Side::Left),
            ("rx", Side::Centre),
        ] {
            assert_eq!(side_and_base(name).0, side, "{name}");
        }
        assert_eq!(drawing_radius(side_and_base("ltoes").1), 0.025);
        assert_eq!(drawing_radius(side_and_base("lowerneck").1), 0.04);
        assert_eq!(drawing_radius(side_and_base("tail").1), 0.03);
    }

    #[test]
    fn comments_start_at_a_token() {
        assert_eq!(strip_comment("length 2 # metres"), "length 2 ");
        assert_eq!(strip_comment("# all"), "");
        assert_eq!(strip_comment("x -1.#IND"), "x -1.#IND");
        assert_eq!(strip_comment("x\t#y"), "x\t");
    }

    #[test]
    fn parse_errors_name_the_file_given() {
        let text = MINI_ASF.replace("     name rtibia", "     name rtibia extra");
        let e = parse_asf(&text, Path::new("some/dir/07.asf")).unwrap_err();
        assert_eq!(e.path, Path::new("some/dir/07.asf"));
        assert!(matches!(e.kind, ErrorKind::WrongValueCount { .. }), "{e}");
        assert!(e.to_string().starts_with("some/dir/07.asf:"), "{e}");
    }
}
