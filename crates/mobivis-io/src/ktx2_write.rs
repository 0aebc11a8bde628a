//! KTX 2.0 writer for uncompressed HDR textures: cubemaps with their mip
//! chain and 2D images (the DFG lookup table).
//!
//! File layout (KTX 2.0 specification, no supercompression):
//!
//! ```text
//! identifier «KTX 20»\r\n\x1A\n | header (9 × u32) | index (DFD, KVD, SGD offsets)
//! | level index: level 0 first, {byteOffset, byteLength, uncompressedByteLength} × levelCount
//! | DFD: dfdTotalSize + one basic descriptor block | KVD: KTXwriter
//! | mip data, smallest level first (levelCount − 1 … 0), each level aligned
//!   to lcm(texel block size, 4); inside a level the faces +X, −X, +Y, −Y,
//!   +Z, −Z follow each other, rows top to bottom, no row or face padding
//! ```
//!
//! No SGD (offset and length 0); `layerCount` 0 (not an array),
//! `pixelDepth` 0. The DFD says linear transfer, BT.709 primaries, RGBSDA
//! model, straight alpha, with the sample layout of each format as
//! KTX-Software's `vk2dfd` writes it.

use std::path::Path;

use mobivis_data::{Cubemap, Face};

use crate::error::IoError;
use crate::png::atomic_write;
use mobivis_data::texel::{pack_f16, pack_rg11b10, pack_rgb9e5};

/// The texel formats the writer stores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Ktx2Format {
    /// `VK_FORMAT_R16G16B16A16_SFLOAT` (97): RGB halves, alpha 1. 8 bytes.
    Rgba16Float,
    /// `VK_FORMAT_B10G11R11_UFLOAT_PACK32` (122), see [`crate::pack_rg11b10`]. 4 bytes.
    Rg11b10Ufloat,
    /// `VK_FORMAT_E5B9G9R9_UFLOAT_PACK32` (123), see [`crate::pack_rgb9e5`]. 4 bytes.
    Rgb9e5Ufloat,
    /// `VK_FORMAT_R16G16_SFLOAT` (83): two halves (2D images only). 4 bytes.
    Rg16Float,
    /// `VK_FORMAT_BC6H_UFLOAT_BLOCK` (143): 4×4 blocks of 16 bytes (1 byte
    /// per texel, unsigned half-float RGB). Cubemaps only, written through a
    /// [`BlockCodec`] with [`write_ktx2_cubemap_with`].
    Bc6hUfloat,
}

/// A block-compression codec for RGB texels, so that this crate can write
/// and read compressed textures without owning an encoder (the encoders
/// live in `mobivis-bake`).
pub trait BlockCodec {
    /// The format the blocks are in (a block format such as [`Ktx2Format::Bc6hUfloat`]).
    fn format(&self) -> Ktx2Format;
    /// Encodes `width × height` texels (rows top to bottom) into blocks,
    /// rows of blocks top to bottom; sizes that are not multiples of the
    /// block are padded by the codec.
    fn encode(&self, texels: &[[f32; 3]], width: u32, height: u32) -> Vec<u8>;
    /// Decodes the blocks of a `width × height` image; `Err` with a reason
    /// when the byte count is wrong.
    fn decode(&self, blocks: &[u8], width: u32, height: u32) -> Result<Vec<[f32; 3]>, String>;
}

impl Ktx2Format {
    /// The `VkFormat` number written in the header.
    pub fn vk_format(self) -> u32 {
        match self {
            Ktx2Format::Rgba16Float => 97,
            Ktx2Format::Rg11b10Ufloat => 122,
            Ktx2Format::Rgb9e5Ufloat => 123,
            Ktx2Format::Rg16Float => 83,
            Ktx2Format::Bc6hUfloat => 143,
        }
    }

    /// Bytes per texel, or per block for block formats.
    pub fn texel_bytes(self) -> u32 {
        match self {
            Ktx2Format::Rgba16Float => 8,
            Ktx2Format::Bc6hUfloat => 16,
            _ => 4,
        }
    }

    /// Side of a block in texels: 4 for block formats, 1 otherwise.
    pub fn block_side(self) -> u32 {
        if self.is_block() { 4 } else { 1 }
    }

    /// Whether this is a block-compressed format (written through a [`BlockCodec`]).
    pub fn is_block(self) -> bool {
        self == Ktx2Format::Bc6hUfloat
    }

    /// Bytes of one `width × height` image in this format (whole blocks).
    pub fn image_bytes(self, width: u32, height: u32) -> usize {
        let b = self.block_side();
        width.div_ceil(b) as usize * height.div_ceil(b) as usize * self.texel_bytes() as usize
    }

    /// The header's `typeSize`: 2 for half components, 4 for `_PACK32`, 1 for blocks.
    fn type_size(self) -> u32 {
        match self {
            Ktx2Format::Rgba16Float | Ktx2Format::Rg16Float => 2,
            Ktx2Format::Bc6hUfloat => 1,
            _ => 4,
        }
    }

    /// Name for messages.
    pub fn name(self) -> &'static str {
        match self {
            Ktx2Format::Rgba16Float => "R16G16B16A16_SFLOAT",
            Ktx2Format::Rg11b10Ufloat => "B10G11R11_UFLOAT_PACK32",
            Ktx2Format::Rgb9e5Ufloat => "E5B9G9R9_UFLOAT_PACK32",
            Ktx2Format::Rg16Float => "R16G16_SFLOAT",
            Ktx2Format::Bc6hUfloat => "BC6H_UFLOAT_BLOCK",
        }
    }

    /// Appends the packed bytes of `texels` (little-endian).
    fn pack_rgb(self, texels: &[[f32; 3]], out: &mut Vec<u8>) {
        for &[r, g, b] in texels {
            match self {
                Ktx2Format::Rgba16Float => {
                    for v in [r, g, b, 1.0] {
                        out.extend(pack_f16(v).to_le_bytes());
                    }
                }
                Ktx2Format::Rg11b10Ufloat => out.extend(pack_rg11b10([r, g, b]).to_le_bytes()),
                Ktx2Format::Rgb9e5Ufloat => out.extend(pack_rgb9e5([r, g, b]).to_le_bytes()),
                // Refused by the callers; red and green would be kept.
                Ktx2Format::Rg16Float => [r, g].iter().for_each(|v| out.extend(pack_f16(*v).to_le_bytes())),
                // Block formats go through a `BlockCodec`; refused by the callers.
                Ktx2Format::Bc6hUfloat => {}
            }
        }
    }

    /// The basic DFD block: `(color model, bytesPlane0, samples)` where a
    /// sample is `(bitOffset, bitLength, channelType with qualifiers,
    /// lower, upper)`.
    fn samples(self) -> Vec<(u32, u32, u32, u32, u32)> {
        const FLOAT: u32 = 0x80;
        const SIGNED: u32 = 0x40;
        const EXPONENT: u32 = 0x20;
        let (neg1, one) = ((-1.0f32).to_bits(), 1.0f32.to_bits());
        match self {
            Ktx2Format::Rgba16Float => [0, 1, 2, 15]
                .iter()
                .enumerate()
                .map(|(i, &ch)| (16 * i as u32, 16, ch | FLOAT | SIGNED, neg1, one))
                .collect(),
            Ktx2Format::Rg16Float => (0..2).map(|ch| (16 * ch, 16, ch | FLOAT | SIGNED, neg1, one)).collect(),
            Ktx2Format::Rg11b10Ufloat => {
                vec![(0, 11, FLOAT, 0, one), (11, 11, 1 | FLOAT, 0, one), (22, 10, 2 | FLOAT, 0, one)]
            }
            // Mantissa then exponent sample per channel; the mantissa upper
            // bound 8448 is what the KTX reference validator expects.
            Ktx2Format::Rgb9e5Ufloat => {
                (0..3).flat_map(|ch| [(9 * ch, 9, ch, 0, 8448), (27, 5, ch | EXPONENT, 15, 31)]).collect()
            }
            // One 128-bit sample, channel KHR_DF_CHANNEL_BC6H_COLOR, unsigned float.
            Ktx2Format::Bc6hUfloat => vec![(0, 128, FLOAT, 0, one)],
        }
    }
}

/// The Data Format Descriptor: `dfdTotalSize` and one basic block.
fn dfd(format: Ktx2Format) -> Vec<u8> {
    let samples = format.samples();
    let block_size = 24 + 16 * samples.len() as u32;
    // KHR_DF_MODEL_RGBSDA (1), or KHR_DF_MODEL_BC6H (133) for blocks.
    let model = if format == Ktx2Format::Bc6hUfloat { 133 } else { 1 };
    let side = format.block_side() - 1;
    let mut words: Vec<u32> = vec![
        4 + block_size,           // dfdTotalSize
        0,                        // vendorId KHR (17 bits) | descriptorType basic (15 bits)
        2 | block_size << 16,     // versionNumber 1.3 | descriptorBlockSize
        model | 1 << 8 | 1 << 16, // colorModel | primaries BT709 | transfer linear | flags straight
        side | side << 8,         // texelBlockDimension 0..3 (stored minus one): 1×1 or 4×4
        format.texel_bytes(),     // bytesPlane0 = texel (block) size, planes 1..7 = 0
        0,
    ];
    for (offset, len, channel, lower, upper) in samples {
        words.extend([offset | (len - 1) << 16 | channel << 24, 0, lower, upper]);
    }
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

/// The key/value data: `KTXwriter` only.
fn kvd() -> Vec<u8> {
    let mut kv = b"KTXwriter\0".to_vec();
    kv.extend(concat!("mobivis-io ", env!("CARGO_PKG_VERSION"), "\0").as_bytes());
    let mut out = (kv.len() as u32).to_le_bytes().to_vec();
    out.extend(kv);
    out.resize(out.len().next_multiple_of(4), 0);
    out
}

/// Assembles a file from the packed bytes of each level (level 0 first).
fn container(format: Ktx2Format, width: u32, height: u32, faces: u32, levels: &[Vec<u8>]) -> Vec<u8> {
    let header = [format.vk_format(), format.type_size(), width, height, 0, 0, faces, levels.len() as u32, 0];
    assemble(header, &dfd(format), lcm(format.texel_bytes() as usize, 4), levels)
}

/// Assembles a file from its header words (`vkFormat`, `typeSize`,
/// `pixelWidth`, `pixelHeight`, `pixelDepth`, `layerCount`, `faceCount`,
/// `levelCount`, `supercompressionScheme`), its DFD and the bytes of each
/// level (level 0 first), each level aligned to `align`.
pub(crate) fn assemble(header: [u32; 9], dfd: &[u8], align: usize, levels: &[Vec<u8>]) -> Vec<u8> {
    let n = levels.len();
    let kvd = kvd();
    let level_index_at = 80;
    let dfd_at = level_index_at + 24 * n;
    let kvd_at = dfd_at + dfd.len();
    // Offsets: smallest level first in the file.
    let mut offsets = vec![0usize; n];
    let mut end = kvd_at + kvd.len();
    for m in (0..n).rev() {
        end = end.next_multiple_of(align);
        offsets[m] = end;
        end += levels[m].len();
    }
    let mut out = Vec::with_capacity(end);
    out.extend([0xab, b'K', b'T', b'X', b' ', b'2', b'0', 0xbb, b'\r', b'\n', 0x1a, b'\n']);
    header.iter().for_each(|w| out.extend(w.to_le_bytes()));
    for w in [dfd_at as u32, dfd.len() as u32, kvd_at as u32, kvd.len() as u32] {
        out.extend(w.to_le_bytes());
    }
    out.extend([0u8; 16]); // sgdByteOffset, sgdByteLength
    for (m, level) in levels.iter().enumerate() {
        for v in [offsets[m] as u64, level.len() as u64, level.len() as u64] {
            out.extend(v.to_le_bytes());
        }
    }
    out.extend(dfd);
    out.extend(&kvd);
    for m in (0..n).rev() {
        out.resize(offsets[m], 0); // mipPadding
        out.extend(&levels[m]);
    }
    out
}

pub(crate) fn lcm(a: usize, b: usize) -> usize {
    let gcd = |mut a: usize, mut b: usize| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    a / gcd(a, b) * b
}

/// Writes `cube` (all its mip levels, six faces) as a KTX2 cubemap in
/// `format` with [`atomic_write`]; returns the bytes written. The texels
/// are packed with the crate's packing functions (NaN → 0, values clamped
/// to the format's range). [`Ktx2Format::Rg16Float`] is refused.
pub fn write_ktx2_cubemap(path: &Path, cube: &Cubemap, format: Ktx2Format) -> Result<u64, IoError> {
    if format == Ktx2Format::Rg16Float {
        return Err(IoError::invalid_argument(path, "a cubemap of RGB radiance cannot be stored as R16G16_SFLOAT"));
    }
    if format.is_block() {
        return Err(IoError::invalid_argument(
            path,
            format!("{} is a block format: write it with write_ktx2_cubemap_with and a codec", format.name()),
        ));
    }
    let levels: Vec<Vec<u8>> = (0..cube.mip_count())
        .map(|m| {
            let s = cube.level_size(m) as usize;
            let mut bytes = Vec::with_capacity(6 * s * s * format.texel_bytes() as usize);
            for face in Face::ALL {
                format.pack_rgb(cube.face(m, face), &mut bytes);
            }
            bytes
        })
        .collect();
    let file = container(format, cube.size(), cube.size(), 6, &levels);
    atomic_write(path, &file)?;
    Ok(file.len() as u64)
}

/// Writes an RGBA cubemap as `R16G16B16A16_SFLOAT` KTX2 (all mip levels,
/// six faces): colour from `rgb`, alpha from channel 0 of `alpha` (a local
/// cubemap's opacity), which must have the same size and levels.
pub fn write_ktx2_cubemap_rgba(path: &Path, rgb: &Cubemap, alpha: &Cubemap) -> Result<u64, IoError> {
    if rgb.size() != alpha.size() || rgb.mip_count() != alpha.mip_count() {
        return Err(IoError::invalid_argument(path, "colour and alpha cubemaps differ in size or levels"));
    }
    let levels: Vec<Vec<u8>> = (0..rgb.mip_count())
        .map(|m| {
            let s = rgb.level_size(m) as usize;
            let mut bytes = Vec::with_capacity(6 * s * s * 8);
            for face in Face::ALL {
                for (c, a) in rgb.face(m, face).iter().zip(alpha.face(m, face)) {
                    for v in [c[0], c[1], c[2], a[0]] {
                        bytes.extend(pack_f16(v).to_le_bytes());
                    }
                }
            }
            bytes
        })
        .collect();
    let file = container(Ktx2Format::Rgba16Float, rgb.size(), rgb.size(), 6, &levels);
    atomic_write(path, &file)?;
    Ok(file.len() as u64)
}

/// Writes `cube` (all mip levels, six faces) as a KTX2 cubemap in the block
/// format of `codec`, each face of each level encoded by
/// [`BlockCodec::encode`] (levels under one block are padded by the codec);
/// [`atomic_write`]; returns the bytes written.
pub fn write_ktx2_cubemap_with(path: &Path, cube: &Cubemap, codec: &dyn BlockCodec) -> Result<u64, IoError> {
    let format = codec.format();
    let levels: Result<Vec<Vec<u8>>, IoError> = (0..cube.mip_count())
        .map(|m| {
            let s = cube.level_size(m);
            let need = format.image_bytes(s, s);
            let mut bytes = Vec::with_capacity(6 * need);
            for face in Face::ALL {
                let blocks = codec.encode(cube.face(m, face), s, s);
                if blocks.len() != need {
                    return Err(IoError::invalid_argument(
                        path,
                        format!(
                            "the {} codec gave {} bytes for a {s}² face, expected {need}",
                            format.name(),
                            blocks.len()
                        ),
                    ));
                }
                bytes.extend(blocks);
            }
            Ok(bytes)
        })
        .collect();
    let file = container(format, cube.size(), cube.size(), 6, &levels?);
    atomic_write(path, &file)?;
    Ok(file.len() as u64)
}

/// The texels of a 2D image for [`write_ktx2_2d`], rows top to bottom.
#[derive(Debug, Clone, Copy)]
pub enum Texels2d<'a> {
    /// Two channels (a DFG LUT: scale, bias), for [`Ktx2Format::Rg16Float`].
    Rg(&'a [[f32; 2]]),
    /// Linear RGB, for the three RGB formats.
    Rgb(&'a [[f32; 3]]),
}

/// Writes a one-level 2D texture of `width × height` texels with
/// [`atomic_write`]; returns the bytes written. `Rg` texels need
/// [`Ktx2Format::Rg16Float`], `Rgb` texels one of the RGB formats.
pub fn write_ktx2_2d(
    path: &Path,
    width: u32,
    height: u32,
    texels: Texels2d<'_>,
    format: Ktx2Format,
) -> Result<u64, IoError> {
    let count = match texels {
        Texels2d::Rg(t) => t.len(),
        Texels2d::Rgb(t) => t.len(),
    };
    let expected = u64::from(width) * u64::from(height);
    if format.is_block() {
        return Err(IoError::invalid_argument(path, format!("{} 2D images are not written", format.name())));
    }
    if width == 0 || height == 0 || count as u64 != expected {
        return Err(IoError::invalid_argument(
            path,
            format!("a {width}×{height} texture needs {expected} texels, got {count}"),
        ));
    }
    let mut bytes = Vec::with_capacity(count * format.texel_bytes() as usize);
    match (texels, format) {
        (Texels2d::Rg(t), Ktx2Format::Rg16Float) => {
            for &[r, g] in t {
                bytes.extend(pack_f16(r).to_le_bytes());
                bytes.extend(pack_f16(g).to_le_bytes());
            }
        }
        (Texels2d::Rgb(t), f) if f != Ktx2Format::Rg16Float => f.pack_rgb(t, &mut bytes),
        (Texels2d::Rg(_), f) | (Texels2d::Rgb(_), f) => {
            return Err(IoError::invalid_argument(
                path,
                format!("these texels do not match the format {} (two channels need R16G16_SFLOAT)", f.name()),
            ));
        }
    }
    let file = container(format, width, height, 1, &[bytes]);
    atomic_write(path, &file)?;
    Ok(file.len() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_aligned_and_smallest_first() {
        let levels = vec![vec![1u8; 6 * 16 * 8], vec![2u8; 6 * 4 * 8], vec![3u8; 6 * 8]];
        let f = container(Ktx2Format::Rgba16Float, 4, 4, 6, &levels);
        let at = |m: usize| u64::from_le_bytes(f[80 + 24 * m..88 + 24 * m].try_into().unwrap()) as usize;
        assert!(at(2) < at(1) && at(1) < at(0), "smallest level first");
        assert!((0..3).all(|m| at(m) % 8 == 0), "aligned to lcm(8, 4)");
        assert_eq!(at(0) + levels[0].len(), f.len());
        assert!(f[at(2)..at(2) + 48].iter().all(|&b| b == 3));
        assert_eq!(lcm(4, 4), 4);
        assert_eq!(lcm(8, 4), 8);
        assert_eq!(kvd().len() % 4, 0);
    }

    /// Our DFDs against the `ktx2` crate's own generator (an independent
    /// transcription of the Khronos Data Format tables): the basic block
    /// after its 8-byte header must match byte for byte.
    #[test]
    fn dfd_matches_the_ktx2_crate_generator() {
        for f in [
            Ktx2Format::Rgba16Float,
            Ktx2Format::Rg11b10Ufloat,
            Ktx2Format::Rgb9e5Ufloat,
            Ktx2Format::Rg16Float,
            Ktx2Format::Bc6hUfloat,
        ] {
            let ours = dfd(f);
            let format = ktx2::Format::new(f.vk_format()).expect("a Vulkan format");
            let (basic, _) = ktx2::dfd::Basic::from_format(format).expect("the generator knows it");
            let theirs = basic.to_vec();
            assert_eq!(&ours[12..], &theirs[..], "{}", f.name());
            assert_eq!(u32::from_le_bytes(ours[0..4].try_into().unwrap()) as usize, ours.len());
        }
    }

    #[test]
    fn block_sizes() {
        let f = Ktx2Format::Bc6hUfloat;
        assert_eq!(
            (f.image_bytes(1, 1), f.image_bytes(4, 4), f.image_bytes(6, 5), f.image_bytes(256, 256)),
            (16, 16, 64, 65536)
        );
        assert_eq!(Ktx2Format::Rgba16Float.image_bytes(3, 2), 48);
    }
}
