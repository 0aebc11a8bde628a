//! A length-only walk over a DICOM file, run before the file is handed to
//! `dicom-object`: the parser allocates whatever an element header claims,
//! so every declared length is first checked against the bytes that
//! actually remain in its container. The walk also finds where the
//! top-level Pixel Data element ends, so that trailing bytes after it (some
//! files carry megabytes of zeros there) are never parsed.

/// Undefined length.
const UNDEF: u32 = 0xFFFF_FFFF;
/// Deepest nesting of sequences accepted.
const MAX_DEPTH: u32 = 32;

/// What the walk found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Walk {
    /// Transfer syntax UID from the file meta group.
    pub(crate) transfer_syntax: String,
    /// Byte offset just after the top-level Pixel Data element (or the end
    /// of the file when there is none, or when the data set is deflated and
    /// cannot be walked).
    pub(crate) end: usize,
    /// Whether a top-level Pixel Data element was found.
    pub(crate) has_pixels: bool,
    /// Byte ranges of the fragments of encapsulated top-level Pixel Data
    /// (the basic offset table item excluded).
    pub(crate) fragments: Vec<(usize, usize)>,
    /// Where the data set starts (after the file meta group).
    pub(crate) dataset: usize,
    /// Byte range of the transfer syntax element in the meta group.
    ts_element: (usize, usize),
}

/// Deflated Explicit VR Little Endian.
pub(crate) const DEFLATED: &str = "1.2.840.10008.1.2.1.99";

impl Walk {
    /// The file `b` (deflated) rebuilt as Explicit VR Little Endian around
    /// its `inflated` data set, ready to be walked again.
    pub(crate) fn rebuild(&self, b: &[u8], inflated: &[u8]) -> Vec<u8> {
        const TS: &[u8; 20] = b"1.2.840.10008.1.2.1\0";
        let (ts0, ts1) = self.ts_element;
        let meta_len = (self.dataset - 144) - (ts1 - ts0) + 8 + TS.len();
        let mut out = Vec::with_capacity(self.dataset + inflated.len());
        out.extend_from_slice(&b[..132]);
        out.extend_from_slice(&[0x02, 0x00, 0x00, 0x00, b'U', b'L', 4, 0]);
        out.extend_from_slice(&(meta_len as u32).to_le_bytes());
        out.extend_from_slice(&b[144..ts0]);
        out.extend_from_slice(&[0x02, 0x00, 0x10, 0x00, b'U', b'I', TS.len() as u8, 0]);
        out.extend_from_slice(TS);
        out.extend_from_slice(&b[ts1..self.dataset]);
        out.extend_from_slice(inflated);
        out
    }
}

/// End of the top-level Pixel Data and its fragments.
type Pixels = Option<(usize, Vec<(usize, usize)>)>;

/// Explicit-VR value representations with a 2-byte length, as
/// `dicom-parser` decodes them: every other VR, unknown ones included
/// (read as UN), has 2 reserved bytes and a 4-byte length.
fn short_vr(vr: &[u8]) -> bool {
    matches!(
        vr,
        b"AE"
            | b"AS"
            | b"AT"
            | b"CS"
            | b"DA"
            | b"DS"
            | b"DT"
            | b"FL"
            | b"FD"
            | b"IS"
            | b"LO"
            | b"LT"
            | b"PN"
            | b"SH"
            | b"SL"
            | b"SS"
            | b"ST"
            | b"TM"
            | b"UI"
            | b"UL"
            | b"US"
    )
}

/// The size of one value of a binary VR: `dicom-parser` reads
/// `length / size` values and leaves the rest of the element unread, so a
/// length that is not a multiple of it would put the parser off by a few
/// bytes, where it reads a header that the walk never checked.
fn value_size(vr: &[u8]) -> Option<usize> {
    match vr {
        b"US" | b"SS" | b"OW" => Some(2),
        b"UL" | b"SL" | b"FL" | b"OF" | b"OL" | b"AT" => Some(4),
        b"FD" | b"OD" | b"SV" | b"UV" | b"OV" => Some(8),
        _ => None,
    }
}

/// The VR `dicom-parser` gives an element of an implicit-VR data set: OW
/// for Pixel Data and overlays, else the standard dictionary's.
fn implicit_vr(group: u16, elem: u16) -> Option<[u8; 2]> {
    use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry};
    if (group, elem) == (0x7FE0, 0x0010) || (group >> 8 == 0x60 && elem == 0x3000) {
        return Some(*b"OW");
    }
    let entry = dicom_dictionary_std::StandardDataDictionary.by_tag(dicom_core::Tag(group, elem))?;
    Some(entry.vr().relaxed().to_bytes())
}

/// Known VRs with a 4-byte length (anything else is read as UN).
fn known_long_vr(vr: &[u8]) -> bool {
    matches!(vr, b"OB" | b"OD" | b"OF" | b"OL" | b"OV" | b"OW" | b"SQ" | b"SV" | b"UC" | b"UN" | b"UR" | b"UT" | b"UV")
}

struct Walker<'a> {
    b: &'a [u8],
    big: bool,
}

impl Walker<'_> {
    fn u16(&self, at: usize) -> u16 {
        let a = [self.b[at], self.b[at + 1]];
        if self.big { u16::from_be_bytes(a) } else { u16::from_le_bytes(a) }
    }

    fn u32(&self, at: usize) -> u32 {
        let a = [self.b[at], self.b[at + 1], self.b[at + 2], self.b[at + 3]];
        if self.big { u32::from_be_bytes(a) } else { u32::from_le_bytes(a) }
    }

    /// Walks elements in `pos..end`. Returns the position after the last
    /// element (or after a delimiter that closes an undefined-length
    /// container) and, at the top level, the end of Pixel Data.
    fn elements(&self, mut pos: usize, end: usize, explicit: bool, depth: u32) -> Result<(usize, Pixels), String> {
        if depth > MAX_DEPTH {
            return Err("sequences nested too deep".into());
        }
        let top = depth == 0;
        while pos < end {
            if end - pos < 8 {
                return Err(format!("element header at byte {pos} is cut off"));
            }
            let (group, elem) = (self.u16(pos), self.u16(pos + 2));
            if group == 0xFFFE {
                let len = self.u32(pos + 4);
                pos += 8;
                match elem {
                    0xE00D | 0xE0DD if !top => return Ok((pos, None)),
                    0xE000 if !top => {
                        pos = self.container(pos, end, len, explicit, depth + 1)?;
                    }
                    _ => return Err(format!("unexpected item tag (FFFE,{elem:04X}) at byte {}", pos - 8)),
                }
                continue;
            }
            let (vr, len, hdr): (Option<[u8; 2]>, u32, usize) = if explicit {
                let raw = [self.b[pos + 4], self.b[pos + 5]];
                let vr = if short_vr(&raw) || known_long_vr(&raw) { raw } else { *b"UN" };
                if !short_vr(&vr) {
                    if end - pos < 12 {
                        return Err(format!("element header at byte {pos} is cut off"));
                    }
                    (Some(vr), self.u32(pos + 8), 12)
                } else {
                    (Some(vr), u32::from(self.u16(pos + 6)), 8)
                }
            } else {
                (None, self.u32(pos + 4), 8)
            };
            let start = pos;
            pos += hdr;
            let pixel = group == 0x7FE0 && elem == 0x0010;
            let mut frags = Vec::new();
            if len == UNDEF {
                if pixel {
                    (pos, frags) = self.fragments(pos, end)?;
                } else {
                    // A sequence; UN with undefined length holds implicit VR LE.
                    let inner_explicit = explicit && vr != Some(*b"UN");
                    let (p, _) = self.elements(pos, end, inner_explicit, depth + 1)?;
                    pos = p;
                }
            } else {
                let len = len as usize;
                if len > end - pos {
                    return Err(format!(
                        "element ({group:04X},{elem:04X}) at byte {start} claims {len} bytes but only {} remain",
                        end - pos
                    ));
                }
                let parsed_vr = vr.or_else(|| implicit_vr(group, elem));
                if let Some(size) = parsed_vr.as_ref().and_then(|v| value_size(v))
                    && !len.is_multiple_of(size)
                {
                    return Err(format!(
                        "element ({group:04X},{elem:04X}) at byte {start} is {} with {len} bytes, not a multiple of {size}",
                        String::from_utf8_lossy(parsed_vr.as_ref().map_or(&b"??"[..], |v| &v[..]))
                    ));
                }
                let is_item = len >= 4 && self.u16(pos) == 0xFFFE && self.u16(pos + 2) == 0xE000;
                if vr == Some(*b"SQ") {
                    self.elements(pos, pos + len, explicit, depth + 1)?;
                } else if is_item && (vr.is_none() || vr == Some(*b"UN")) {
                    // A sequence the parser may find through its dictionary.
                    self.elements(pos, pos + len, false, depth + 1)?;
                }
                pos += len;
            }
            if top && pixel {
                return Ok((pos, Some((pos, frags))));
            }
        }
        Ok((pos, None))
    }

    /// An item of `len` bytes (or undefined) at `pos`.
    fn container(&self, pos: usize, end: usize, len: u32, explicit: bool, depth: u32) -> Result<usize, String> {
        if len == UNDEF {
            return Ok(self.elements(pos, end, explicit, depth)?.0);
        }
        let len = len as usize;
        if len > end - pos {
            return Err(format!("item at byte {} claims {len} bytes but only {} remain", pos - 8, end - pos));
        }
        self.elements(pos, pos + len, explicit, depth)?;
        Ok(pos + len)
    }

    /// Encapsulated pixel data: items of opaque bytes up to the sequence
    /// delimiter.
    fn fragments(&self, mut pos: usize, end: usize) -> Result<(usize, Vec<(usize, usize)>), String> {
        let mut frags = Vec::new();
        loop {
            if end - pos < 8 {
                return Err("encapsulated pixel data is cut off".into());
            }
            let (group, elem, len) = (self.u16(pos), self.u16(pos + 2), self.u32(pos + 4));
            pos += 8;
            match (group, elem) {
                (0xFFFE, 0xE0DD) => {
                    // The first item is the basic offset table.
                    if !frags.is_empty() {
                        frags.remove(0);
                    }
                    return Ok((pos, frags));
                }
                (0xFFFE, 0xE000) if len != UNDEF && len as usize <= end - pos => {
                    frags.push((pos, pos + len as usize));
                    pos += len as usize;
                }
                _ => return Err(format!("bad pixel data fragment at byte {}", pos - 8)),
            }
        }
    }
}

/// Walks `b` (a whole file with its 128-byte preamble and `DICM`).
pub(crate) fn walk(b: &[u8]) -> Result<Walk, String> {
    if b.len() < 132 || &b[128..132] != b"DICM" {
        return Err("not a DICOM file (no DICM preamble)".into());
    }
    // File meta group: explicit VR little endian, group 0002, announced by
    // its group length, which `dicom-object` trusts: it must be exact.
    let w = Walker { b, big: false };
    let mut pos = 132;
    let cut = || "file meta group is cut off".to_string();
    if b.len() < pos + 12
        || w.u16(pos) != 0x0002
        || w.u16(pos + 2) != 0x0000
        || &b[pos + 4..pos + 6] != b"UL"
        || w.u16(pos + 6) != 4
    {
        return Err("file meta group does not start with its group length (0002,0000)".into());
    }
    let group_len = w.u32(pos + 8) as usize;
    pos += 12;
    let meta_start = pos;
    let mut ts = None;
    let mut ts_element = (0, 0);
    while b.len() - pos >= 8 && w.u16(pos) == 0x0002 {
        let elem = w.u16(pos + 2);
        let long = !short_vr(&b[pos + 4..pos + 6]);
        if long && b.len() - pos < 12 {
            return Err(cut());
        }
        let (len, hdr) = if long { (w.u32(pos + 8) as usize, 12) } else { (w.u16(pos + 6) as usize, 8) };
        if len > b.len() - pos - hdr {
            return Err(format!("file meta element (0002,{elem:04X}) claims {len} bytes but the file ends first"));
        }
        if elem == 0x0010 {
            let s = String::from_utf8_lossy(&b[pos + hdr..pos + hdr + len]);
            ts = Some(s.trim_end_matches(['\0', ' ']).trim().to_string());
            ts_element = (pos, pos + hdr + len);
        }
        pos += hdr + len;
    }
    if pos - meta_start != group_len {
        return Err(format!(
            "file meta group length says {group_len} bytes but its elements take {}",
            pos - meta_start
        ));
    }
    let transfer_syntax = ts.ok_or("file meta group has no transfer syntax")?;
    let (explicit, big) = match transfer_syntax.as_str() {
        "1.2.840.10008.1.2" => (false, false),
        "1.2.840.10008.1.2.2" => (true, true),
        // Deflated: the caller inflates and rebuilds the file, then walks again.
        DEFLATED => {
            return Ok(Walk {
                transfer_syntax,
                end: b.len(),
                has_pixels: true,
                fragments: Vec::new(),
                dataset: pos,
                ts_element,
            });
        }
        _ => (true, false),
    };
    let w = Walker { b, big };
    let (_, pixels) = w.elements(pos, b.len(), explicit, 0)?;
    let (end, has_pixels, fragments) = match pixels {
        Some((end, fragments)) => (end, true, fragments),
        None => (b.len(), false, Vec::new()),
    };
    Ok(Walk { transfer_syntax, end, has_pixels, fragments, dataset: pos, ts_element })
}
