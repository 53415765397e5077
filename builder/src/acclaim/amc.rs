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

use super::{AcclaimError, Asf, ErrorKind, last_line, strip_bom};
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
    /// A motion from its parts: `values` holds `channel_count` values per frame number, and the
    /// frame numbers increase. `None` when they do not fit together.
    pub fn new(channel_count: usize, frame_numbers: Vec<u32>, values: Vec<f32>) -> Option<Motion> {
        let fits = frame_numbers.len().checked_mul(channel_count) == Some(values.len());
        let increasing = frame_numbers.windows(2).all(|w| w[0] < w[1]);
        (fits && increasing).then_some(Motion {
            channel_count,
            frame_numbers,
            values,
        })
    }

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
    Parser::new(strip_bom(text), asf)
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

/// The read position in the text, and the skeleton's layout of entries and channels.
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
    /// Entries with channels: each must appear in every frame.
    required: usize,
    metres_per_unit: f64,
}

/// The motion read so far, and the bookkeeping of the frame under way.
struct Reading {
    /// `:DEGREES` (true) or `:RADIANS` (false), once the header has said.
    degrees: Option<bool>,
    /// Whether the header said `:FULLY-SPECIFIED`.
    fully_specified: bool,
    /// Per channel: the factor to radians or metres. Filled at the first frame.
    factors: Vec<f64>,
    /// Per channel: the largest accepted magnitude in file units. Filled at the first frame.
    limits: Vec<f64>,
    frame_numbers: Vec<u32>,
    values: Vec<f32>,
    /// The open frame.
    frame: Option<Frame>,
    /// Where the first frame's bone lines start (to guess the size of the rest).
    first_frame_pos: usize,
    /// The ordinal of the frame in which each entry was last seen.
    stamp: Vec<usize>,
    /// `hint[e]`: the entry that followed entry `e` last time; `hint[entries.len()]`: the first
    /// entry of a frame. CMU files keep one bone order throughout, so this almost always hits.
    hint: Vec<usize>,
    /// The entry of the last bone line (`entries.len()` at the start of a frame).
    previous: usize,
}

impl Reading {
    /// Nothing read yet, for a skeleton of `entry_count` entries (the root and the bones).
    fn new(entry_count: usize) -> Reading {
        Reading {
            degrees: None,
            fully_specified: false,
            factors: Vec::new(),
            limits: Vec::new(),
            frame_numbers: Vec::new(),
            values: Vec::new(),
            frame: None,
            first_frame_pos: 0,
            stamp: vec![0; entry_count],
            hint: vec![usize::MAX; entry_count + 1],
            previous: entry_count,
        }
    }
}

/// Each channel's conversion, borrowed from the [`Reading`].
#[derive(Clone, Copy)]
struct ChannelScale<'r> {
    factors: &'r [f64],
    limits: &'r [f64],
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
        let required = entries.iter().filter(|e| e.count > 0).count();
        Parser {
            text,
            bytes: text.as_bytes(),
            pos: 0,
            line: 1,
            required,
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

    /// Reads the whole text, line by line: header keywords, frame numbers and bone lines.
    fn run(mut self) -> Result<Motion, Failure> {
        let mut reading = Reading::new(self.entries.len());
        loop {
            self.skip_blanks();
            let Some(first) = self.peek() else { break };
            match first {
                b'\n' => {
                    self.pos += 1;
                    self.line += 1;
                }
                b'#' => self.skip_to_newline(),
                b':' => self.header_line(&mut reading)?,
                b'0'..=b'9' => self.frame_line(&mut reading)?,
                _ => self.bone_line(&mut reading)?,
            }
        }
        self.finish(reading)
    }

    /// A header keyword line (`:FULLY-SPECIFIED`, `:DEGREES`, `:RADIANS`), each at most once
    /// and only before the first frame.
    fn header_line(&mut self, reading: &mut Reading) -> Result<(), Failure> {
        let token = self.token();
        let keyword = lossy(token).into_owned();
        if reading.frame.is_some() {
            return Err((self.line, ErrorKind::HeaderAfterFrames(keyword)));
        }
        let upper = keyword.to_ascii_uppercase();
        match upper.as_str() {
            ":FULLY-SPECIFIED" => {
                if std::mem::replace(&mut reading.fully_specified, true) {
                    return Err((self.line, ErrorKind::DuplicateKeyword(keyword)));
                }
            }
            ":DEGREES" | ":RADIANS" => {
                if reading.degrees.replace(upper == ":DEGREES").is_some() {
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
        self.expect_line_end("the end of the line after the header keyword")
    }

    /// A frame number line: closes the frame before it (complete, with a smaller number) and
    /// opens a new one. The first frame needs the header's angle unit.
    fn frame_line(&mut self, reading: &mut Reading) -> Result<(), Failure> {
        let line = self.line;
        let number = self.frame_number()?;
        self.expect_line_end("the end of the line after the frame number")?;
        match &reading.frame {
            None => {
                let Some(degrees) = reading.degrees else {
                    return Err((line, ErrorKind::Missing("the :DEGREES or :RADIANS header")));
                };
                self.scale_channels(degrees, reading);
                reading.first_frame_pos = self.pos;
            }
            Some(done) => {
                self.check_complete(done, &reading.stamp)?;
                if number <= done.number {
                    return Err((
                        line,
                        ErrorKind::FrameOutOfOrder {
                            previous: done.number,
                            found: number,
                        },
                    ));
                }
                if reading.frame_numbers.len() == 1 {
                    reserve_like_first_frame(
                        &mut reading.frame_numbers,
                        &mut reading.values,
                        self.channel_count,
                        self.pos - reading.first_frame_pos,
                        self.bytes.len() - self.pos,
                    );
                }
            }
        }
        let base = reading.values.len();
        reading.values.resize(base + self.channel_count, 0.0);
        reading.frame_numbers.push(number);
        reading.frame = Some(Frame {
            number,
            line,
            base,
            ordinal: reading.frame_numbers.len(),
            seen: 0,
        });
        reading.previous = self.entries.len();
        Ok(())
    }

    /// Fills each channel's factor to radians or metres and its largest accepted magnitude in
    /// file units, once the header has said degrees or radians.
    fn scale_channels(&self, degrees: bool, reading: &mut Reading) {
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
            reading.factors.push(factor);
            reading.limits.push(max / factor);
        }
    }

    /// A bone line of the open frame: the bone, once per frame, and its values.
    fn bone_line(&mut self, reading: &mut Reading) -> Result<(), Failure> {
        let line = self.line;
        let name = self.token();
        let Some(current) = reading.frame.as_mut() else {
            return Err((line, ErrorKind::DataBeforeFrame));
        };
        let entry = self.entry_named(name, line, &mut reading.hint, reading.previous)?;
        reading.previous = entry;
        // `entry` indexes `entries` (a hit of the guess or of the index) and `stamp`.
        let (offset, count) = (self.entries[entry].offset, self.entries[entry].count);
        if reading.stamp[entry] == current.ordinal {
            let bone = lossy(name).into_owned();
            return Err((
                line,
                ErrorKind::DuplicateBoneInFrame {
                    frame: current.number,
                    bone,
                },
            ));
        }
        reading.stamp[entry] = current.ordinal;
        if count > 0 {
            current.seen += 1;
        }
        let frame_values = &mut reading.values[current.base..current.base + self.channel_count];
        let scale = ChannelScale {
            factors: &reading.factors,
            limits: &reading.limits,
        };
        self.bone_values(name, line, offset..offset + count, scale, frame_values)
    }

    /// The entry of the bone `name`: first the one that followed `previous` last time, else
    /// by name (and remembered for next time).
    #[inline]
    fn entry_named(
        &self,
        name: &[u8],
        line: usize,
        hint: &mut [usize],
        previous: usize,
    ) -> Result<usize, Failure> {
        let guess = hint.get(previous).copied().unwrap_or(usize::MAX);
        match self.entries.get(guess) {
            Some(e) if e.name == name => Ok(guess),
            _ => {
                let Some(&found) = self.index.get(name) else {
                    return Err((line, ErrorKind::UnknownBone(lossy(name).into_owned())));
                };
                if let Some(slot) = hint.get_mut(previous) {
                    *slot = found;
                }
                Ok(found)
            }
        }
    }

    /// The values of a bone line, exactly one per channel of `channels`, each checked against
    /// its limit and converted into `frame_values`.
    #[inline]
    fn bone_values(
        &mut self,
        name: &[u8],
        line: usize,
        channels: std::ops::Range<usize>,
        scale: ChannelScale<'_>,
        frame_values: &mut [f32],
    ) -> Result<(), Failure> {
        let count = channels.len();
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
            let channel = channels.start + k;
            let max = scale.limits[channel];
            // `raw` is finite (see `number`).
            if raw.abs() > max {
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
            frame_values[channel] = (raw * scale.factors[channel]) as f32;
            k += 1;
        }
        if k != count {
            return Err((line, wrong_count(name, count, k)));
        }
        Ok(())
    }

    /// The end of the text: the last frame must be complete, and there must be one.
    fn finish(self, reading: Reading) -> Result<Motion, Failure> {
        match &reading.frame {
            None => Err((last_line(self.text), ErrorKind::NoFrames)),
            Some(done) => {
                self.check_complete(done, &reading.stamp)?;
                Ok(Motion {
                    channel_count: self.channel_count,
                    frame_numbers: reading.frame_numbers,
                    values: reading.values,
                })
            }
        }
    }

    /// Every entry with channels appeared in `frame`.
    fn check_complete(&self, frame: &Frame, stamp: &[usize]) -> Result<(), Failure> {
        if frame.seen == self.required {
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

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::super::fixtures::{MINI_AMC, MINI_ASF, mini};
    use super::super::parse_asf;
    use super::*;
    use glam::Vec3;
    use kamae_core::joints::Joint;
    use std::f32::consts::FRAC_PI_2;

    fn close(a: Vec3, b: Vec3) -> bool {
        a.abs_diff_eq(b, 1e-5)
    }

    fn mini_motion() -> Motion {
        parse_amc(MINI_AMC, Path::new("mini.amc"), &mini()).unwrap()
    }

    #[test]
    fn frames_are_numbered_and_laid_out_in_channel_order() {
        let m = mini_motion();
        assert_eq!(m.len(), 3);
        assert_eq!(m.frame_numbers(), [1, 2, 3]);
        assert_eq!(m.channel_count(), 24);
        assert_eq!(m.values().len(), 72);
        // Channels: root 0..6, lfemur 6 7, ltibia 8, rfemur 9 10 11, rtibia 12, thorax 13..16,
        // lhumerus 16..19, lradius 19, rhumerus 20..23, rradius 23 (the skeleton's bone order,
        // not the file's line order).
        let mut expected = [0.0f32; 24];
        (expected[6], expected[7]) = (FRAC_PI_2, FRAC_PI_2);
        (expected[9], expected[10], expected[11]) = (FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2);
        assert_eq!(m.frame(1).unwrap(), expected);
        let mut first = [0.0f32; 24];
        first[19] = FRAC_PI_2;
        assert_eq!(m.frame(0).unwrap(), first);
        assert_eq!(m.frame(3), None);
        let numbers: Vec<u32> = m
            .frames()
            .map(|(n, v)| {
                assert_eq!(v.len(), 24);
                n
            })
            .collect();
        assert_eq!(numbers, [1, 2, 3]);
    }

    #[test]
    fn a_ninety_degree_elbow_puts_the_wrist_straight_above_it() {
        // Frame 1: lradius rz = 90. Elbow at (0.3, 1.5, 0); the 0.25 m forearm along +x turns
        // about z to +y: the wrist is at (0.3, 1.75, 0).
        let asf = mini();
        let s = &asf.skeleton;
        let m = mini_motion();
        let j = s.major_joints(&s.pose(m.frame(0).unwrap()));
        assert!(close(j[Joint::LeftElbow.index()], Vec3::new(0.3, 1.5, 0.0)));
        assert!(
            close(j[Joint::LeftWrist.index()], Vec3::new(0.3, 1.75, 0.0)),
            "{}",
            j[Joint::LeftWrist.index()]
        );
        assert!(close(
            j[Joint::RightWrist.index()],
            Vec3::new(-0.55, 1.5, 0.0)
        ));
    }

    #[test]
    fn two_dofs_about_a_turned_axis_apply_in_the_listed_order() {
        // Frame 2, lfemur: axis 0 0 90 (C = Rz(90)), dof rx ry = 90 90, so the thigh turns by
        // C·Ry(90)·Rx(90)·C⁻¹. Its direction d = (0, -0.4, 0): C⁻¹d = (-0.4, 0, 0); Rx(90)
        // keeps it; Ry(90) gives (0, 0, 0.4); C keeps it. Hip end (0.1, 1, 0), so the knee is at
        // (0.1, 1, 0.4) and the straight shin puts the ankle at (0.1, 1, 0.8). Applying Ry
        // before Rx would give (0.4, 0, 0) instead; ignoring the axis, (-0.4, 0, 0).
        let asf = mini();
        let s = &asf.skeleton;
        let m = mini_motion();
        let j = s.major_joints(&s.pose(m.frame(1).unwrap()));
        assert!(
            close(j[Joint::LeftKnee.index()], Vec3::new(0.1, 1.0, 0.4)),
            "{}",
            j[Joint::LeftKnee.index()]
        );
        assert!(close(j[Joint::LeftAnkle.index()], Vec3::new(0.1, 1.0, 0.8)));
    }

    #[test]
    fn three_dofs_about_a_turned_axis_apply_in_the_listed_order() {
        // Frame 2, rfemur: axis 90 0 0 (C = Rx(90)), dof rx ry rz = 90 -90 90. With
        // d = (0, -0.4, 0): C⁻¹d = (0, 0, 0.4); Rx(90) gives (0, -0.4, 0); Ry(-90) keeps it;
        // Rz(90) gives (0.4, 0, 0); C keeps it. Hip end (-0.1, 1, 0): knee (0.3, 1, 0), ankle
        // (0.7, 1, 0). Every other order of the three rotations gives another point.
        let asf = mini();
        let s = &asf.skeleton;
        let m = mini_motion();
        let j = s.major_joints(&s.pose(m.frame(1).unwrap()));
        assert!(
            close(j[Joint::RightKnee.index()], Vec3::new(0.3, 1.0, 0.0)),
            "{}",
            j[Joint::RightKnee.index()]
        );
        assert!(close(
            j[Joint::RightAnkle.index()],
            Vec3::new(0.7, 1.0, 0.0)
        ));
    }

    #[test]
    fn the_root_moves_and_turns_the_figure() {
        // Frame 3: root translation (1, 0, 2) on the rest position (0, 1, 0), turned 90 degrees
        // about y: the left hip (0.1 along +x) ends up 0.1 along -z.
        let asf = mini();
        let s = &asf.skeleton;
        let posed = s.pose(mini_motion().frame(2).unwrap());
        assert!(close(posed.root, Vec3::new(1.0, 1.0, 2.0)));
        assert!(
            close(posed.bone_end[0], Vec3::new(1.0, 1.0, 1.9)),
            "{}",
            posed.bone_end[0]
        );
    }

    #[test]
    fn radians_and_degrees_give_the_same_motion() {
        let asf = mini();
        let rad = parse_amc(
            include_str!("../../tests/fixtures/mini_rad.amc"),
            Path::new("r.amc"),
            &asf,
        )
        .unwrap();
        let deg = mini_motion();
        assert_eq!(rad.frame_numbers(), deg.frame_numbers());
        for (a, b) in rad.values().iter().zip(deg.values()) {
            assert!((a - b).abs() < 1e-6, "{a} {b}");
        }
    }

    #[test]
    fn crlf_tabs_and_runs_of_blanks_give_the_same_motion() {
        let asf = mini();
        let path = super::super::fixtures::dir().join("mini_crlf.amc");
        let bytes = std::fs::read(&path).unwrap();
        assert!(
            bytes.windows(2).filter(|w| w == b"\r\n").count() >= 38,
            "the fixture must keep its CRLF"
        );
        assert!(bytes.contains(&b'\t'));
        assert_eq!(super::super::read_amc(&path, &asf).unwrap(), mini_motion());
        // And the same text converted here, in case a checkout rewrote the file's endings.
        let crlf = MINI_AMC.replace('\n', "\r\n").replace(' ', " \t  ");
        assert_eq!(parse_amc(&crlf, &path, &asf).unwrap(), mini_motion());
    }

    #[test]
    fn root_translation_is_in_the_skeleton_length_unit() {
        // `length 0.45`: a root translation of 45 is 45 / 0.45 * 0.0254 = 2.54 m, on top of the
        // rest position 1 / 0.45 * 0.0254 = 0.056444 m.
        let asf = parse_asf(
            &MINI_ASF.replace("  length 0.0254", "  length 0.45"),
            Path::new("a.asf"),
        )
        .unwrap();
        let amc = MINI_AMC.replacen("root 0 0 0 0 0 0", "root 0 45 0 0 0 0", 1);
        let m = parse_amc(&amc, Path::new("a.amc"), &asf).unwrap();
        assert!((m.frame(0).unwrap()[1] - 2.54).abs() < 1e-6);
        let posed = asf.skeleton.pose(m.frame(0).unwrap());
        assert!(
            (posed.root.y - (2.54 + 0.056_444_44)).abs() < 1e-6,
            "{}",
            posed.root
        );
        // Rotations do not scale.
        assert_eq!(m.frame(0).unwrap()[19], FRAC_PI_2);
    }

    #[test]
    fn gaps_in_frame_numbers_and_listed_bones_without_channels_are_accepted() {
        let asf = mini();
        let amc = MINI_AMC
            .replacen("\n2\n", "\n20\nlhipjoint\n", 1)
            .replacen("\n3\n", "\n31\n", 1);
        let m = parse_amc(&amc, Path::new("a.amc"), &asf).unwrap();
        assert_eq!(m.frame_numbers(), [1, 20, 31]);
        let amc = MINI_AMC.replacen("\n2\n", "\n2\nlhipjoint 0\n", 1);
        let e = parse_amc(&amc, Path::new("a.amc"), &asf).unwrap_err();
        assert!(
            matches!(
                e.kind,
                ErrorKind::WrongValueCount {
                    expected: 0,
                    found: 1,
                    ..
                }
            ),
            "{e}"
        );
        assert_eq!(e.line, Some(16));
    }

    #[test]
    fn fast_numbers_match_the_standard_library() {
        let mut cases: Vec<String> = [
            "0",
            "-0",
            "1",
            "+1",
            "12.5",
            "-12.5",
            ".5",
            "5.",
            "-0.000123",
            "3.64024e-015",
            "-7.62852e-016",
            "1e22",
            "1e-22",
            "1E5",
            "2.5e+3",
            "123456789012345678",
            "0.1",
            "0.2",
            "0.3",
            "179.999",
            "-1.53601e-011",
            "9007199254740993",
            "1e23",
            "1e-30",
            "00012.50",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        // Numbers as CMU writes them (6 significant digits, sometimes an exponent).
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..20_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let mantissa = (state % 2_000_000) as f64 / 1000.0 - 1000.0;
            let s = match state % 3 {
                0 => format!("{mantissa}"),
                1 => format!("{:.6e}", mantissa),
                _ => format!("{:.4}", mantissa / 7.0),
            };
            cases.push(s);
        }
        for s in &cases {
            let expected: f64 = s.parse().unwrap();
            match fast_number(s.as_bytes(), 0) {
                Some((v, end)) => {
                    assert_eq!(end, s.len(), "{s}");
                    assert_eq!(v.to_bits(), expected.to_bits(), "{s}: {v} vs {expected}");
                }
                // Declined: the caller falls back on the standard library.
                None => assert!(
                    s.len() > 15 || s.contains("e23") || s.contains("e-30"),
                    "{s} declined"
                ),
            }
        }
        for bad in ["-", ".", "e5", "-.e1", "1e", "1e+"] {
            assert!(fast_number(bad.as_bytes(), 0).is_none(), "{bad}");
        }
    }

    #[test]
    fn motions_can_be_made_from_parts_that_fit() {
        let m = Motion::new(2, vec![1, 2], vec![0.0, 1.0, 2.0, 3.0]).unwrap();
        assert_eq!(m.frame(1).unwrap(), [2.0, 3.0]);
        assert!(Motion::new(2, vec![1, 2], vec![0.0; 3]).is_none());
        assert!(Motion::new(1, vec![2, 1], vec![0.0; 2]).is_none());
        let empty = Motion::new(0, vec![5], vec![]).unwrap();
        assert_eq!(empty.frames().collect::<Vec<_>>(), [(5, &[][..])]);
    }

    #[test]
    fn a_byte_order_mark_is_ignored() {
        let text = format!("\u{feff}{MINI_AMC}");
        assert_eq!(
            parse_amc(&text, Path::new("a.amc"), &mini()).unwrap(),
            mini_motion()
        );
    }

    #[test]
    fn an_empty_file_has_no_frames() {
        let e = parse_amc("", Path::new("e.amc"), &mini()).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::NoFrames));
        assert_eq!(e.line, Some(1));
    }
}
