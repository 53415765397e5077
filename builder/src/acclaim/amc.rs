//! AMC motion files.
//!
//! Layout: optional `#` comment lines, the header (`:FULLY-SPECIFIED`, and `:DEGREES` or
//! `:RADIANS`, one of which is required because nothing else says how to read the angles), then
//! frames: a line with the frame number followed by one line `name v1 v2 …` per bone, `root`
//! included. The root's values follow its `order`; a bone's follow its `dof` list. Every bone
//! with channels must appear exactly once in every frame (CMU files are fully specified);
//! bones without channels may be left out. Frame numbers must increase (CMU: 1, 2, 3, …).
//!
//! The parser works on bytes, one pass, with no allocation per line: it predicts each bone
//! line's name from the previous frame's order, parses decimal numbers with an exact fast path
//! (falling back to the standard library for anything unusual) and writes the converted values
//! straight into the output.

use super::{AcclaimError, Asf, ErrorKind, last_line};
use kamae_core::skeleton::Dof;
use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;

/// A motion: frames of channel values for one skeleton.
///
/// Frame `i` holds [`Skeleton::channel_count`] values laid out exactly as
/// [`Skeleton::channels`] orders them (the root's `order`, then each bone's `dof`s in the
/// skeleton's bone order), rotations in radians and translations in metres, ready for
/// [`Skeleton::pose`].
///
/// [`Skeleton::channel_count`]: kamae_core::skeleton::Skeleton::channel_count
/// [`Skeleton::channels`]: kamae_core::skeleton::Skeleton::channels
/// [`Skeleton::pose`]: kamae_core::skeleton::Skeleton::pose
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Motion {
    channel_count: usize,
    frame_numbers: Vec<u32>,
    values: Vec<f32>,
}

impl Motion {
    /// Channel values per frame.
    pub fn channel_count(&self) -> usize {
        self.channel_count
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frame_numbers.len()
    }

    /// True when there are no frames.
    pub fn is_empty(&self) -> bool {
        self.frame_numbers.is_empty()
    }

    /// The frame numbers as written in the file, increasing.
    pub fn frame_numbers(&self) -> &[u32] {
        &self.frame_numbers
    }

    /// All values, frame after frame: `len() * channel_count()` of them.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// The channel values of frame `index` (0-based, not the frame number).
    pub fn frame(&self, index: usize) -> Option<&[f32]> {
        if index >= self.len() {
            return None;
        }
        let start = index * self.channel_count;
        self.values.get(start..start + self.channel_count)
    }

    /// Every frame as (frame number, channel values).
    pub fn frames(&self) -> impl ExactSizeIterator<Item = (u32, &[f32])> + '_ {
        self.frame_numbers
            .iter()
            .enumerate()
            .map(|(i, &n)| (n, self.frame(i).unwrap_or_default()))
    }
}

/// Largest accepted magnitude of a rotation value, radians (about 160 turns: CMU roots and
/// thumbs reach 9 turns).
const MAX_ROTATION_RADIANS: f64 = 1000.0;
/// Largest accepted magnitude of a translation value, metres.
const MAX_TRANSLATION_METRES: f64 = 1000.0;

/// One line-owner of an AMC frame: the root or a bone, and where its values go.
struct Entry<'s> {
    name: &'s [u8],
    /// First channel of the entry within a frame.
    offset: usize,
    /// Number of channels.
    count: usize,
}

/// Parses an AMC file's text for the skeleton of `asf` (whose units convert the translations).
/// `path` is only used to name the file in errors.
pub fn parse_amc(text: &str, path: &Path, asf: &Asf) -> Result<Motion, AcclaimError> {
    Parser::new(text, asf)
        .run()
        .map_err(|(line, kind)| AcclaimError::new(path, line, kind))
}

/// The frame being read.
struct Frame {
    number: u32,
    line: usize,
    /// Index of its first value in `values`.
    base: usize,
    /// Its 1-based ordinal, stamped on the entries it has seen.
    ordinal: usize,
    /// Entries with channels seen so far.
    seen: usize,
}

struct Parser<'t> {
    text: &'t str,
    bytes: &'t [u8],
    /// Read position.
    pos: usize,
    /// 1-based line of `pos`.
    line: usize,
    entries: Vec<Entry<'t>>,
    index: HashMap<&'t [u8], usize>,
    channels: Vec<Dof>,
    channel_count: usize,
    metres_per_unit: f64,
}

type Failure = (usize, ErrorKind);

#[inline]
fn is_blank(b: u8) -> bool {
    b == b' ' || b == b'\t' || b == b'\r'
}

#[inline]
fn is_separator(b: u8) -> bool {
    is_blank(b) || b == b'\n'
}

impl<'t> Parser<'t> {
    fn new(text: &'t str, asf: &'t Asf) -> Parser<'t> {
        let skeleton = &asf.skeleton;
        let mut entries = Vec::with_capacity(skeleton.bones.len() + 1);
        entries.push(Entry {
            name: b"root",
            offset: 0,
            count: skeleton.root.order.len(),
        });
        let mut offset = skeleton.root.order.len();
        for bone in &skeleton.bones {
            entries.push(Entry {
                name: bone.name.as_bytes(),
                offset,
                count: bone.dofs.len(),
            });
            offset += bone.dofs.len();
        }
        let index = entries
            .iter()
            .enumerate()
            .map(|(i, e)| (e.name, i))
            .collect();
        Parser {
            text,
            bytes: text.as_bytes(),
            pos: 0,
            line: 1,
            entries,
            index,
            channels: skeleton.channels().collect(),
            channel_count: offset,
            metres_per_unit: asf.units.metres_per_unit(),
        }
    }

    #[inline]
    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.pos).copied()
    }

    #[inline]
    fn skip_blanks(&mut self) {
        while self.peek().is_some_and(is_blank) {
            self.pos += 1;
        }
    }

    /// The token at the read position (up to a blank or the end of the line).
    #[inline]
    fn token(&mut self) -> &'t [u8] {
        let start = self.pos;
        while self.peek().is_some_and(|b| !is_separator(b)) {
            self.pos += 1;
        }
        self.bytes.get(start..self.pos).unwrap_or_default()
    }

    /// At the end of the line's content: a newline, the end of the text or a comment.
    #[inline]
    fn at_line_end(&self) -> bool {
        matches!(self.peek(), None | Some(b'\n' | b'#'))
    }

    /// Skips the rest of the line, up to (not past) its newline.
    fn skip_to_newline(&mut self) {
        while self.peek().is_some_and(|b| b != b'\n') {
            self.pos += 1;
        }
    }

    /// Only blanks or a comment may follow on this line.
    fn expect_line_end(&mut self, after: &'static str) -> Result<(), Failure> {
        self.skip_blanks();
        if !self.at_line_end() {
            let found = lossy(self.token()).into_owned();
            return Err((
                self.line,
                ErrorKind::Expected {
                    expected: after,
                    found,
                },
            ));
        }
        self.skip_to_newline();
        Ok(())
    }

    /// A number token.
    #[inline]
    fn number(&mut self) -> Result<f64, Failure> {
        if let Some((value, end)) = fast_number(self.bytes, self.pos)
            && self.bytes.get(end).is_none_or(|&b| is_separator(b))
        {
            self.pos = end;
            return Ok(value);
        }
        // Anything the fast path declines: the standard library decides, on the whole token.
        let start = self.pos;
        let token = self.token();
        let text = self.text.get(start..self.pos).unwrap_or_default();
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err((self.line, ErrorKind::NotFinite(lossy(token).into_owned()))),
            Err(_) => Err((self.line, ErrorKind::NotANumber(lossy(token).into_owned()))),
        }
    }

    /// A frame number line's number.
    fn frame_number(&mut self) -> Result<u32, Failure> {
        let start = self.pos;
        let mut value: u64 = 0;
        while let Some(d) = self
            .peek()
            .map(|b| b.wrapping_sub(b'0'))
            .filter(|&d| d <= 9)
        {
            // Saturate: anything past u32 is reported below, whatever its size.
            value = (value * 10 + u64::from(d)).min(u64::from(u32::MAX) + 1);
            self.pos += 1;
        }
        if self.peek().is_some_and(|b| !is_separator(b)) {
            self.pos = start;
            let token = lossy(self.token()).into_owned();
            return Err((
                self.line,
                ErrorKind::Expected {
                    expected: "a frame number or a bone name",
                    found: token,
                },
            ));
        }
        u32::try_from(value).map_err(|_| {
            let what = "the frame number".to_owned();
            (
                self.line,
                ErrorKind::OutOfRange {
                    what,
                    value: value as f64,
                    min: 0.0,
                    max: f64::from(u32::MAX),
                },
            )
        })
    }

    fn run(mut self) -> Result<Motion, Failure> {
        let cc = self.channel_count;
        let n_entries = self.entries.len();
        let required = self.entries.iter().filter(|e| e.count > 0).count();
        // Per channel: the factor to radians or metres and the largest accepted magnitude in
        // file units. Filled once the header has said degrees or radians.
        let mut factors: Vec<f64> = Vec::new();
        let mut limits: Vec<f64> = Vec::new();
        let mut degrees: Option<bool> = None;
        let mut fully_specified = false;
        let mut frame_numbers: Vec<u32> = Vec::new();
        let mut values: Vec<f32> = Vec::new();
        let mut frame: Option<Frame> = None;
        let mut first_frame_pos = 0;
        // The ordinal of the frame in which each entry was last seen.
        let mut stamp = vec![0usize; n_entries];
        // hint[e]: the entry that followed entry e last time; hint[n_entries]: the first entry
        // of a frame. CMU files keep one bone order throughout, so this almost always hits.
        let mut hint = vec![usize::MAX; n_entries + 1];
        let mut previous = n_entries;

        loop {
            self.skip_blanks();
            let Some(first) = self.peek() else { break };
            match first {
                b'\n' => {
                    self.pos += 1;
                    self.line += 1;
                }
                b'#' => self.skip_to_newline(),
                b':' => {
                    let token = self.token();
                    let keyword = lossy(token).into_owned();
                    if frame.is_some() {
                        return Err((self.line, ErrorKind::HeaderAfterFrames(keyword)));
                    }
                    let upper = keyword.to_ascii_uppercase();
                    match upper.as_str() {
                        ":FULLY-SPECIFIED" => {
                            if std::mem::replace(&mut fully_specified, true) {
                                return Err((self.line, ErrorKind::DuplicateKeyword(keyword)));
                            }
                        }
                        ":DEGREES" | ":RADIANS" => {
                            if degrees.replace(upper == ":DEGREES").is_some() {
                                return Err((self.line, ErrorKind::DuplicateKeyword(keyword)));
                            }
                        }
                        _ => {
                            let kind = ErrorKind::UnknownKeyword {
                                keyword,
                                context: "the AMC header",
                            };
                            return Err((self.line, kind));
                        }
                    }
                    self.expect_line_end("the end of the line after the header keyword")?;
                }
                b'0'..=b'9' => {
                    let line = self.line;
                    let number = self.frame_number()?;
                    self.expect_line_end("the end of the line after the frame number")?;
                    match &frame {
                        None => {
                            let Some(degrees) = degrees else {
                                return Err((
                                    line,
                                    ErrorKind::Missing("the :DEGREES or :RADIANS header"),
                                ));
                            };
                            let angle = if degrees {
                                std::f64::consts::PI / 180.0
                            } else {
                                1.0
                            };
                            for dof in &self.channels {
                                let (factor, max) = if dof.is_rotation() {
                                    (angle, MAX_ROTATION_RADIANS)
                                } else {
                                    (self.metres_per_unit, MAX_TRANSLATION_METRES)
                                };
                                factors.push(factor);
                                limits.push(max / factor);
                            }
                            first_frame_pos = self.pos;
                        }
                        Some(done) => {
                            self.check_complete(done, &stamp, required)?;
                            if number <= done.number {
                                return Err((
                                    line,
                                    ErrorKind::FrameOutOfOrder {
                                        previous: done.number,
                                        found: number,
                                    },
                                ));
                            }
                            if frame_numbers.len() == 1 {
                                reserve_like_first_frame(
                                    &mut frame_numbers,
                                    &mut values,
                                    cc,
                                    self.pos - first_frame_pos,
                                    self.bytes.len() - self.pos,
                                );
                            }
                        }
                    }
                    let base = values.len();
                    values.resize(base + cc, 0.0);
                    frame_numbers.push(number);
                    frame = Some(Frame {
                        number,
                        line,
                        base,
                        ordinal: frame_numbers.len(),
                        seen: 0,
                    });
                    previous = n_entries;
                }
                _ => {
                    let line = self.line;
                    let name = self.token();
                    let Some(current) = frame.as_mut() else {
                        return Err((line, ErrorKind::DataBeforeFrame));
                    };
                    let guess = hint.get(previous).copied().unwrap_or(usize::MAX);
                    let entry = match self.entries.get(guess) {
                        Some(e) if e.name == name => guess,
                        _ => {
                            let Some(&found) = self.index.get(name) else {
                                return Err((
                                    line,
                                    ErrorKind::UnknownBone(lossy(name).into_owned()),
                                ));
                            };
                            if let Some(slot) = hint.get_mut(previous) {
                                *slot = found;
                            }
                            found
                        }
                    };
                    previous = entry;
                    // `entry` indexes `entries` (a hit of the guess or of the index) and `stamp`.
                    let (offset, count) = (self.entries[entry].offset, self.entries[entry].count);
                    if stamp[entry] == current.ordinal {
                        let bone = lossy(name).into_owned();
                        return Err((
                            line,
                            ErrorKind::DuplicateBoneInFrame {
                                frame: current.number,
                                bone,
                            },
                        ));
                    }
                    stamp[entry] = current.ordinal;
                    if count > 0 {
                        current.seen += 1;
                    }
                    let mut k = 0;
                    loop {
                        self.skip_blanks();
                        if self.at_line_end() {
                            break;
                        }
                        if k == count {
                            let mut found = k;
                            while !self.at_line_end() {
                                self.token();
                                self.skip_blanks();
                                found += 1;
                            }
                            return Err((line, wrong_count(name, count, found)));
                        }
                        let raw = self.number()?;
                        // k < count, so the channel is within this entry's run and the frame.
                        let channel = offset + k;
                        let max = limits[channel];
                        if !(raw.abs() <= max) {
                            let what = format!("value {} of `{}`", k + 1, lossy(name));
                            return Err((
                                line,
                                ErrorKind::OutOfRange {
                                    what,
                                    value: raw,
                                    min: -max,
                                    max,
                                },
                            ));
                        }
                        values[current.base + channel] = (raw * factors[channel]) as f32;
                        k += 1;
                    }
                    if k != count {
                        return Err((line, wrong_count(name, count, k)));
                    }
                }
            }
        }
        match &frame {
            None => Err((last_line(self.text), ErrorKind::NoFrames)),
            Some(done) => {
                self.check_complete(done, &stamp, required)?;
                Ok(Motion {
                    channel_count: cc,
                    frame_numbers,
                    values,
                })
            }
        }
    }

    /// Every entry with channels appeared in `frame`.
    fn check_complete(
        &self,
        frame: &Frame,
        stamp: &[usize],
        required: usize,
    ) -> Result<(), Failure> {
        if frame.seen == required {
            return Ok(());
        }
        let missing = self
            .entries
            .iter()
            .zip(stamp)
            .find(|(e, s)| e.count > 0 && **s != frame.ordinal)
            .map_or_else(String::new, |(e, _)| lossy(e.name).into_owned());
        Err((
            frame.line,
            ErrorKind::BoneMissingFromFrame {
                frame: frame.number,
                bone: missing,
            },
        ))
    }
}

/// Reserves room for the rest of the file, assuming its frames are the size of the first one.
/// Bounded by the file's size (a value takes at least two bytes), never by a number in it.
fn reserve_like_first_frame(
    numbers: &mut Vec<u32>,
    values: &mut Vec<f32>,
    cc: usize,
    frame_bytes: usize,
    rest: usize,
) {
    let frames = rest / frame_bytes.max(1) + 2;
    numbers.reserve(frames);
    values.reserve(frames.saturating_mul(cc).min(rest / 2 + cc));
}

fn wrong_count(name: &[u8], expected: usize, found: usize) -> ErrorKind {
    ErrorKind::WrongValueCount {
        what: format!("bone `{}`", lossy(name)),
        expected,
        found,
    }
}

fn lossy(bytes: &[u8]) -> Cow<'_, str> {
    String::from_utf8_lossy(bytes)
}

/// Exact powers of ten representable in an f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// A decimal number (`-12.5`, `3.64e-015`) starting at `pos`, and the position after it; `None`
/// when the text is not such a number or the result could be inexact, for the caller to fall
/// back on the standard library. Exact: a mantissa below 2^53 and a power of ten up to 10^22 are
/// both exact in an f64, so their product or quotient is correctly rounded.
#[inline]
fn fast_number(b: &[u8], mut pos: usize) -> Option<(f64, usize)> {
    let digit = |pos: usize| b.get(pos).map(|c| c.wrapping_sub(b'0')).filter(|&d| d <= 9);
    let negative = match b.get(pos) {
        Some(b'-') => {
            pos += 1;
            true
        }
        Some(b'+') => {
            pos += 1;
            false
        }
        _ => false,
    };
    let mut mantissa: u64 = 0;
    // Significant digits in the mantissa; past 19 the mantissa would overflow.
    let mut significant = 0;
    let mut exponent: i32 = 0;
    let mut any_digit = false;
    while let Some(d) = digit(pos) {
        any_digit = true;
        if significant < 19 {
            mantissa = mantissa * 10 + u64::from(d);
            significant += u32::from(mantissa != 0);
        } else {
            exponent += 1;
        }
        pos += 1;
    }
    if b.get(pos) == Some(&b'.') {
        pos += 1;
        while let Some(d) = digit(pos) {
            any_digit = true;
            if significant < 19 {
                mantissa = mantissa * 10 + u64::from(d);
                significant += u32::from(mantissa != 0);
                exponent -= 1;
            }
            pos += 1;
        }
    }
    if !any_digit {
        return None;
    }
    if matches!(b.get(pos), Some(b'e' | b'E')) {
        pos += 1;
        let negative_exponent = match b.get(pos) {
            Some(b'-') => {
                pos += 1;
                true
            }
            Some(b'+') => {
                pos += 1;
                false
            }
            _ => false,
        };
        let mut e: i32 = 0;
        let mut any = false;
        while let Some(d) = digit(pos) {
            any = true;
            e = (e * 10 + i32::from(d)).min(100_000);
            pos += 1;
        }
        if !any {
            return None;
        }
        exponent += if negative_exponent { -e } else { e };
    }
    if mantissa >= 1 << 53 {
        return None;
    }
    let m = mantissa as f64;
    let value = if mantissa == 0 {
        0.0
    } else if (0..=22).contains(&exponent) {
        m * POW10[exponent as usize]
    } else if (-22..0).contains(&exponent) {
        m / POW10[(-exponent) as usize]
    } else {
        return None;
    };
    Some((if negative { -value } else { value }, pos))
}
