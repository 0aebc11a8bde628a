//! GPU-ready layouts of a [`Volume`]: which texture holds it (a 3D texture
//! or a mosaic of its slices in 2D pages, Noguera et al. 2012), in which
//! texel format (full precision, 8 bits, or block-compressed slice by slice,
//! Valencia & Vázquez 2013), at which resolution — chosen under a GPU memory
//! budget by [`plan_volume`] — and the texels themselves, built by
//! [`VolumeAsset::build`] without a GPU, so the same bytes can be uploaded
//! or baked into a file.
//!
//! Block encoders live outside this crate (`mobivis-bake`), behind
//! [`SliceCodec`].

use glam::{Mat4, Vec3};

use crate::{Volume, VoxelData, VoxelType};

/// Which texture layout holds a volume on the GPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VolumePath {
    /// A 3D texture where it holds the volume at full resolution, else a
    /// mosaic where that does, else the 3D texture downsampled (or the
    /// mosaic downsampled, without 3D textures).
    #[default]
    Auto,
    /// A 3D texture (downsampled to the tier's 3D limit where needed).
    Texture3d,
    /// A mosaic of 2D slices in the pages of a 2D array texture.
    Mosaic,
}

impl std::str::FromStr for VolumePath {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(VolumePath::Auto),
            "3d" => Ok(VolumePath::Texture3d),
            "mosaic" => Ok(VolumePath::Mosaic),
            other => Err(format!("unknown volume path '{other}' (expected auto, 3d or mosaic)")),
        }
    }
}

/// A block-compressed format for scalar slices. Every encoder takes 8-bit
/// slices (the voxel values quantized over their range).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VolumeCodec {
    /// BC4 (RGTC1): one channel, 4×4 blocks of 8 bytes. Vulkan, D3D, Metal on Macs.
    Bc4,
    /// BC1 (DXT1): RGB 5:6:5 endpoints, the value in all three channels; 4×4 blocks of 8 bytes.
    Bc1,
    /// ETC2 RGB8: the value in all three channels; 4×4 blocks of 8 bytes. OpenGL ES 3, WebGL2 where exposed.
    Etc2,
    /// EAC R11: one channel of 11 bits; 4×4 blocks of 8 bytes. OpenGL ES 3.
    Eac,
    /// ASTC 4×4 (LDR, luminance): 16 bytes per block, 8 bits per texel.
    Astc4x4,
    /// ASTC 6×6: 3.56 bits per texel.
    Astc6x6,
    /// ASTC 8×8: 2 bits per texel.
    Astc8x8,
}

/// The GPU feature family a codec needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CodecFamily {
    /// `TEXTURE_COMPRESSION_BC`.
    Bc,
    /// `TEXTURE_COMPRESSION_ETC2` (ETC2 and EAC).
    Etc2,
    /// `TEXTURE_COMPRESSION_ASTC` (LDR).
    Astc,
}

impl CodecFamily {
    /// The family's name for messages.
    pub fn name(self) -> &'static str {
        match self {
            CodecFamily::Bc => "BC",
            CodecFamily::Etc2 => "ETC2 / EAC",
            CodecFamily::Astc => "ASTC",
        }
    }
}

impl VolumeCodec {
    /// Every codec, in the order the help lists them.
    pub const ALL: [VolumeCodec; 7] = [
        VolumeCodec::Bc4,
        VolumeCodec::Bc1,
        VolumeCodec::Etc2,
        VolumeCodec::Eac,
        VolumeCodec::Astc4x4,
        VolumeCodec::Astc6x6,
        VolumeCodec::Astc8x8,
    ];

    /// The name `--compress` takes.
    pub fn name(self) -> &'static str {
        match self {
            VolumeCodec::Bc4 => "bc4",
            VolumeCodec::Bc1 => "bc1",
            VolumeCodec::Etc2 => "etc2",
            VolumeCodec::Eac => "eac",
            VolumeCodec::Astc4x4 => "astc4x4",
            VolumeCodec::Astc6x6 => "astc6x6",
            VolumeCodec::Astc8x8 => "astc8x8",
        }
    }

    /// Block side in texels.
    pub fn block(self) -> u32 {
        match self {
            VolumeCodec::Astc6x6 => 6,
            VolumeCodec::Astc8x8 => 8,
            _ => 4,
        }
    }

    /// Bytes per block.
    pub fn block_bytes(self) -> u32 {
        match self {
            VolumeCodec::Astc4x4 | VolumeCodec::Astc6x6 | VolumeCodec::Astc8x8 => 16,
            _ => 8,
        }
    }

    /// The feature family it needs.
    pub fn family(self) -> CodecFamily {
        match self {
            VolumeCodec::Bc4 | VolumeCodec::Bc1 => CodecFamily::Bc,
            VolumeCodec::Etc2 | VolumeCodec::Eac => CodecFamily::Etc2,
            _ => CodecFamily::Astc,
        }
    }

    /// Whether the value is stored in R, G and B (the sampler averages
    /// them); otherwise in R alone.
    pub fn is_rgb(self) -> bool {
        matches!(self, VolumeCodec::Bc1 | VolumeCodec::Etc2)
    }

    /// Bits per texel.
    pub fn bits_per_texel(self) -> f64 {
        self.block_bytes() as f64 * 8.0 / (self.block() * self.block()) as f64
    }

    /// Bytes of a `w × h` slice (whole blocks).
    pub fn slice_bytes(self, w: u32, h: u32) -> u64 {
        let b = self.block();
        w.div_ceil(b) as u64 * h.div_ceil(b) as u64 * self.block_bytes() as u64
    }
}

impl std::fmt::Display for VolumeCodec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What `--compress` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compress {
    /// No block compression (8 bits at least; 16 where the budget allows).
    None,
    /// Full precision where the budget allows, else 8 bits, else the
    /// smallest-loss block format the adapter samples, else downsampling.
    #[default]
    Auto,
    /// This block format.
    Codec(VolumeCodec),
}

impl std::str::FromStr for Compress {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim().to_ascii_lowercase();
        match s.as_str() {
            "none" => Ok(Compress::None),
            "auto" => Ok(Compress::Auto),
            _ => VolumeCodec::ALL.iter().find(|c| c.name() == s).map(|&c| Compress::Codec(c)).ok_or_else(|| {
                format!(
                    "unknown compression '{s}' (expected none, auto, bc4, bc1, etc2, eac, astc4x4, astc6x6 or astc8x8)"
                )
            }),
        }
    }
}

/// The texel format of a volume texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TexelFormat {
    /// 8 bits normalized.
    R8Unorm,
    /// Four slices of 8 bits in the RGBA channels (a packed mosaic).
    Rgba8Unorm,
    /// 16 bits normalized (filterable only where the adapter says so).
    R16Unorm,
    /// Half float over the normalized value range (11 significant bits).
    R16Float,
    /// 32-bit float (filterable only where the adapter says so).
    R32Float,
    /// Block-compressed.
    Block(VolumeCodec),
}

impl TexelFormat {
    /// Bytes per texel of an uncompressed format (0 for block formats).
    pub fn texel_bytes(self) -> u32 {
        match self {
            TexelFormat::R8Unorm => 1,
            TexelFormat::R16Unorm | TexelFormat::R16Float => 2,
            TexelFormat::R32Float | TexelFormat::Rgba8Unorm => 4,
            TexelFormat::Block(_) => 0,
        }
    }

    /// Bytes of a `w × h × layers` texture.
    pub fn bytes(self, w: u32, h: u32, layers: u32) -> u64 {
        let one = match self {
            TexelFormat::Block(c) => c.slice_bytes(w, h),
            f => w as u64 * h as u64 * f.texel_bytes() as u64,
        };
        one * layers as u64
    }

    /// Block side (1 for uncompressed formats).
    pub fn block(self) -> u32 {
        match self {
            TexelFormat::Block(c) => c.block(),
            _ => 1,
        }
    }

    /// Significant bits of the stored value.
    pub fn bits(self) -> u32 {
        match self {
            TexelFormat::R8Unorm | TexelFormat::Rgba8Unorm => 8,
            TexelFormat::R16Unorm => 16,
            TexelFormat::R16Float => 11,
            TexelFormat::R32Float => 24,
            TexelFormat::Block(VolumeCodec::Eac) => 11,
            TexelFormat::Block(_) => 8,
        }
    }

    /// A short name (`r8unorm`, `bc4`, …) for run names and messages.
    pub fn name(self) -> String {
        match self {
            TexelFormat::Block(c) => c.name().to_string(),
            f => format!("{f:?}").to_ascii_lowercase(),
        }
    }
}

/// What the adapter offers a volume (`Gpu::volume_caps` in mobivis-render
/// fills it in; tests build their own).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VolumeCaps {
    /// The tier's name, for messages.
    pub tier: String,
    /// Largest 3D texture side, 0 without 3D textures.
    pub max_3d: u32,
    /// Largest 2D texture side.
    pub max_2d: u32,
    /// Most array layers.
    pub max_layers: u32,
    /// R16Unorm is filterable.
    pub r16unorm: bool,
    /// R32Float is filterable.
    pub r32float: bool,
    /// BC formats are sampled in 2D textures.
    pub bc: bool,
    /// ETC2 / EAC formats are sampled in 2D textures.
    pub etc2: bool,
    /// ASTC LDR formats are sampled in 2D textures.
    pub astc: bool,
    /// BC formats are allowed in 3D textures.
    pub bc_3d: bool,
    /// ASTC formats are allowed in 3D textures.
    pub astc_3d: bool,
    /// The default memory budget for a volume, in bytes.
    pub default_budget: u64,
}

impl VolumeCaps {
    /// The target profiles of `mobivis bake volume --target`, for baking
    /// without the device at hand: `phone` (an OpenGL ES 3.2 / WebGL2
    /// phone: 4096² pages, 3D textures of 256, ETC2 / EAC and ASTC, 256 MB),
    /// `webgl2` (the WebGL2 minimums: 2048² pages, 3D textures of 256, no
    /// block formats guaranteed, 256 MB) and `desktop` (BC, also in 3D
    /// textures, 16-bit filtering, 2 GB).
    pub fn target(name: &str) -> Option<VolumeCaps> {
        let webgl2 = VolumeCaps {
            tier: "webgl2".into(),
            max_3d: 256,
            max_2d: 2048,
            max_layers: 256,
            r16unorm: false,
            r32float: false,
            bc: false,
            etc2: false,
            astc: false,
            bc_3d: false,
            astc_3d: false,
            default_budget: 256 << 20,
        };
        match name {
            "webgl2" => Some(webgl2),
            "phone" => Some(VolumeCaps { tier: "phone".into(), max_2d: 4096, etc2: true, astc: true, ..webgl2 }),
            "desktop" => Some(VolumeCaps {
                tier: "desktop".into(),
                max_3d: 2048,
                max_2d: 16384,
                max_layers: 2048,
                r16unorm: true,
                r32float: true,
                bc: true,
                bc_3d: true,
                default_budget: 2048 << 20,
                ..webgl2
            }),
            _ => None,
        }
    }

    /// Whether the adapter samples `codec` in 2D textures.
    pub fn has(&self, codec: VolumeCodec) -> bool {
        match codec.family() {
            CodecFamily::Bc => self.bc,
            CodecFamily::Etc2 => self.etc2,
            CodecFamily::Astc => self.astc,
        }
    }

    /// Whether the adapter allows `codec` in 3D textures.
    pub fn has_3d(&self, codec: VolumeCodec) -> bool {
        self.max_3d > 0
            && match codec.family() {
                CodecFamily::Bc => self.bc && self.bc_3d,
                CodecFamily::Etc2 => false,
                CodecFamily::Astc => self.astc && self.astc_3d,
            }
    }
}

/// What the caller asks of [`plan_volume`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VolumeRequest {
    /// The texture layout.
    pub path: VolumePath,
    /// Block compression.
    pub compress: Compress,
    /// The GPU memory budget for the volume texture in bytes (`None`: the
    /// adapter's default, [`VolumeCaps::default_budget`]).
    pub budget: Option<u64>,
    /// Pack four consecutive slices into the RGBA channels of one mosaic
    /// tile (8 bits each): a quarter of the tiles, and one fetch serves both
    /// slices of a sample three times in four.
    pub pack: bool,
}

/// How the slices of a `w × h × d` volume tile 2D pages: each slice is a
/// tile — the slice with a one-texel border that repeats its edge, so
/// bilinear filtering never reads a neighbour, padded (repeating the edge
/// too) to whole compression blocks — `tiles_x` to a row, `per_page` to a
/// page, pages in a 2D array texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MosaicLayout {
    /// Voxels per axis.
    pub dims: [u32; 3],
    /// Tiles per row.
    pub tiles_x: u32,
    /// Tiles per page.
    pub per_page: u32,
    /// Page width in texels.
    pub width: u32,
    /// Page height in texels.
    pub height: u32,
    /// Pages holding slices.
    pub pages: u32,
    /// Tile width and height in texels: the slice, its border and the
    /// padding to whole blocks.
    pub stride: [u32; 2],
    /// Slices per tile: 1, or 4 packed in RGBA (slice `z` in channel `z % 4`
    /// of tile `z / 4`).
    pub channels: u32,
}

/// Array layers a mosaic texture has: its pages, and at least two (a
/// one-slice volume gets an empty second page, see [`MosaicLayout::fit`]).
pub fn mosaic_layers(m: &MosaicLayout) -> u32 {
    m.pages.max(2)
}

impl MosaicLayout {
    /// The layout of `dims` in pages of at most `max_2d` texels per side and
    /// at most `max_pages` pages, or `None` where it does not fit.
    pub fn fit(dims: [u32; 3], max_2d: u32, max_pages: u32) -> Option<Self> {
        Self::fit_blocks(dims, max_2d, max_pages, 1)
    }

    /// [`Self::fit`] with tiles of whole `block × block` compression blocks
    /// (so no block mixes two slices).
    pub fn fit_blocks(dims: [u32; 3], max_2d: u32, max_pages: u32, block: u32) -> Option<Self> {
        Self::fit_with(dims, max_2d, max_pages, block, 1)
    }

    /// [`Self::fit_blocks`] with `channels` slices per tile (1, or 4 packed in RGBA).
    pub fn fit_with(dims: [u32; 3], max_2d: u32, max_pages: u32, block: u32, channels: u32) -> Option<Self> {
        let b = block.max(1);
        let ch = channels.max(1);
        let tiles = dims[2].div_ceil(ch);
        let (tw, th) = ((dims[0] + 2).div_ceil(b) * b, (dims[1] + 2).div_ceil(b) * b);
        if dims.contains(&0) || tw > max_2d || th > max_2d {
            return None;
        }
        // At least two pages where there are two slices: wgpu's GL backend
        // makes a one-layer texture a plain 2D texture, which cannot be
        // viewed as an array (splitting costs no memory).
        let (cap_x, rows_max) = (max_2d / tw, max_2d / th);
        let most = (cap_x * rows_max).min(tiles.div_ceil(2));
        let pages = tiles.div_ceil(most);
        if pages > max_pages {
            return None;
        }
        // The tiles spread evenly over the pages; as few rows as fit, each
        // as short as it can be (no empty slots beyond the last row's).
        let per_page = tiles.div_ceil(pages);
        let rows = per_page.div_ceil(cap_x.min(per_page));
        let tiles_x = per_page.div_ceil(rows);
        Some(MosaicLayout {
            dims,
            tiles_x,
            per_page,
            width: tiles_x * tw,
            height: rows * th,
            pages,
            stride: [tw, th],
            channels: ch,
        })
    }

    /// Tile width and height in texels (the slice, its border and padding).
    pub fn tile(&self) -> (u32, u32) {
        (self.stride[0], self.stride[1])
    }

    /// The page of slice `z` and the texel of its tile's corner (border
    /// included); the slice is in channel `z % channels` of that tile.
    pub fn origin(&self, z: u32) -> (u32, u32, u32) {
        let (tw, th) = self.tile();
        let t = z / self.channels.max(1);
        let (page, k) = (t / self.per_page, t % self.per_page);
        (page, (k % self.tiles_x) * tw, (k / self.tiles_x) * th)
    }

    /// Lays out `voxels` (`bpp` bytes each, x fastest) into the pages, one
    /// after the other, rows packed, `channels × bpp` bytes per texel;
    /// texels outside every tile (and channels past the last slice) are zero.
    pub fn arrange(&self, voxels: &[u8], bpp: usize) -> Vec<u8> {
        let [w, h, d] = self.dims.map(|v| v as usize);
        let (tw, th) = (self.stride[0] as usize, self.stride[1] as usize);
        let (pw, ph) = (self.width as usize, self.height as usize);
        let ch = self.channels.max(1) as usize;
        let texel = bpp * ch;
        let mut out = vec![0u8; pw * ph * self.pages as usize * texel];
        for z in 0..d {
            let (page, ox, oy) = self.origin(z as u32);
            let base = page as usize * pw * ph;
            let at = (z % ch) * bpp;
            for ty in 0..th {
                let y = ty.saturating_sub(1).min(h - 1);
                for tx in 0..tw {
                    let x = tx.saturating_sub(1).min(w - 1);
                    let src = ((z * h + y) * w + x) * bpp;
                    let dst = (base + (oy as usize + ty) * pw + ox as usize + tx) * texel + at;
                    out[dst..dst + bpp].copy_from_slice(&voxels[src..src + bpp]);
                }
            }
        }
        out
    }
}

/// Where a volume's texels are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VolumeLayout {
    /// One 3D texture (its width and height padded to whole blocks).
    Texture3d,
    /// A mosaic of slices (the texture is a 2D array of its pages).
    Mosaic(MosaicLayout),
}

/// What [`plan_volume`] chose, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct VolumePlan {
    /// The layout, of the stored (downsampled) dims.
    pub layout: VolumeLayout,
    /// Voxels per axis on the GPU.
    pub dims: [u32; 3],
    /// Downsampling factors per axis (1: full resolution).
    pub factors: [u32; 3],
    /// Texel format.
    pub format: TexelFormat,
    /// The texture's width, height and depth or layers.
    pub size: [u32; 3],
    /// Bytes of the texture.
    pub bytes: u64,
    /// The budget it was planned under.
    pub budget: u64,
    /// The path and format taken, and why ("mosaic: …; eac: 2:1, fits 256 MB").
    pub choice: String,
    /// What had to be reduced (precision, resolution), for the user.
    pub notes: Vec<String>,
}

/// The full-precision uncompressed format of a voxel type on `caps`.
fn full_format(ty: VoxelType, caps: &VolumeCaps) -> TexelFormat {
    match ty {
        VoxelType::U8 => TexelFormat::R8Unorm,
        VoxelType::F32 if caps.r32float => TexelFormat::R32Float,
        // 16 bits over the value range: more than R16Float's 11, and a
        // format software rasterizers filter without conversion.
        VoxelType::I16 | VoxelType::U16 | VoxelType::F32 if caps.r16unorm => TexelFormat::R16Unorm,
        _ => TexelFormat::R16Float,
    }
}

fn texture_size(layout: &VolumeLayout, dims: [u32; 3], format: TexelFormat) -> [u32; 3] {
    match layout {
        VolumeLayout::Mosaic(m) => [m.width, m.height, mosaic_layers(m)],
        VolumeLayout::Texture3d => {
            let b = format.block();
            [dims[0].div_ceil(b) * b, dims[1].div_ceil(b) * b, dims[2]]
        }
    }
}

fn mb(bytes: u64) -> String {
    let m = bytes as f64 / (1u64 << 20) as f64;
    if m >= 10.0 { format!("{m:.0} MB") } else { format!("{m:.1} MB") }
}

/// Chooses the layout, texel format and resolution of a volume of `dims`
/// voxels of type `ty` on `caps` for `req`:
///
/// - the path: a 3D texture where one holds the volume (auto), else a
///   mosaic, else the larger of the two downsampled;
/// - the format: full precision where it fits the budget, then (with
///   `--compress auto`) 8 bits, then BC4 or EAC (2:1 over 8 bits), ASTC 6×6
///   and 8×8 — the first the adapter samples on that path that fits;
/// - the resolution: halved, thirded, … on every axis until the smallest
///   allowed format fits the budget.
///
/// `Err` says why a request cannot be met (a 3D texture on a tier without
/// them, a block format the adapter lacks).
pub fn plan_volume(
    caps: &VolumeCaps,
    dims: [u32; 3],
    ty: VoxelType,
    req: &VolumeRequest,
) -> Result<VolumePlan, String> {
    let budget = req.budget.unwrap_or(caps.default_budget).max(1);
    let [a, b, c] = dims;
    if dims.contains(&0) {
        return Err(format!("a {a}×{b}×{c} volume has no voxels"));
    }
    let fits3 = caps.max_3d > 0 && dims.iter().all(|&d| d <= caps.max_3d);
    let fits_mosaic = MosaicLayout::fit(dims, caps.max_2d, caps.max_layers).is_some();
    let codec_asked = match req.compress {
        Compress::Codec(c) => Some(c),
        _ => None,
    };
    if let Some(codec) = codec_asked
        && !caps.has(codec)
    {
        let has: Vec<&str> =
            [(caps.bc, "bc4, bc1"), (caps.etc2, "etc2, eac"), (caps.astc, "astc4x4, astc6x6, astc8x8")]
                .iter()
                .filter(|(ok, _)| *ok)
                .map(|(_, n)| *n)
                .collect();
        return Err(format!(
            "{codec}: this adapter does not sample {} textures (it has: {})",
            codec.family().name(),
            if has.is_empty() { "no block formats".to_string() } else { has.join(", ") }
        ));
    }
    // The path: as asked, or (auto) the 3D texture where it holds the
    // volume, else the mosaic — unless the other keeps more voxels or
    // better texels in the budget (a phone without 3D block formats keeps
    // a CT at full resolution as an EAC mosaic rather than a downsampled
    // 3D texture).
    let on = |mosaic: bool, why: String| plan_on(caps, dims, ty, req, budget, mosaic, why);
    if req.pack {
        if req.path == VolumePath::Texture3d {
            return Err("packing slices into RGBA needs the mosaic path (--path mosaic or auto)".into());
        }
        if let Some(c) = codec_asked {
            return Err(format!("{c}: packed slices are 8-bit RGBA, not block-compressed (--compress none or auto)"));
        }
        return on(true, "mosaic: four slices packed in RGBA per tile, as asked".to_string());
    }
    match req.path {
        VolumePath::Texture3d => {
            if caps.max_3d == 0 {
                return Err(format!(
                    "the '{}' tier has no 3D textures: use the mosaic path (--path mosaic or auto)",
                    caps.tier
                ));
            }
            if let Some(codec) = codec_asked
                && !caps.has_3d(codec)
            {
                return Err(format!("{codec}: this adapter has no 3D textures of {codec}: use --path mosaic"));
            }
            on(false, "3d: as asked".to_string())
        }
        VolumePath::Mosaic => on(true, "mosaic: as asked".to_string()),
        VolumePath::Auto => {
            if caps.max_3d == 0 {
                return on(true, format!("mosaic: the '{}' tier has no 3D textures", caps.tier));
            }
            if let Some(codec) = codec_asked.filter(|&c| !caps.has_3d(c)) {
                return on(true, format!("mosaic: this adapter has no 3D textures of {codec}"));
            }
            let why3 = if fits3 {
                format!("3d: {a}×{b}×{c} fits 3D textures of {} per axis", caps.max_3d)
            } else {
                format!("3d: {a}×{b}×{c} is over the 3D limit of {} per axis: downsampled", caps.max_3d)
            };
            let p3 = on(false, why3)?;
            if !fits_mosaic {
                return Ok(p3);
            }
            let whym = if fits3 {
                "mosaic: it keeps more of the volume in the budget than a 3D texture (no 3D textures of its format here)"
                    .to_string()
            } else {
                format!(
                    "mosaic: {a}×{b}×{c} is over the 3D limit of {} per axis, and its slices fit 2D pages of {}",
                    caps.max_3d, caps.max_2d
                )
            };
            let pm = on(true, whym)?;
            let voxels = |p: &VolumePlan| p.dims.iter().map(|&d| d as u64).product::<u64>();
            let key = |p: &VolumePlan| (voxels(p), std::cmp::Reverse(quality_rank(p.format, ty, caps)));
            Ok(if key(&pm) > key(&p3) { pm } else { p3 })
        }
    }
}

/// Lower is better: full precision, 8 bits, BC4 / EAC / others, ASTC 6×6, ASTC 8×8.
fn quality_rank(f: TexelFormat, ty: VoxelType, caps: &VolumeCaps) -> u32 {
    match f {
        f if f == full_format(ty, caps) => 0,
        TexelFormat::R8Unorm | TexelFormat::Rgba8Unorm => 1,
        TexelFormat::Block(VolumeCodec::Astc6x6) => 3,
        TexelFormat::Block(VolumeCodec::Astc8x8) => 4,
        _ => 2,
    }
}

/// [`plan_volume`] on one path.
fn plan_on(
    caps: &VolumeCaps,
    dims: [u32; 3],
    ty: VoxelType,
    req: &VolumeRequest,
    budget: u64,
    mosaic: bool,
    mut why: String,
) -> Result<VolumePlan, String> {
    let [a, b, c] = dims;
    let codec_asked = match req.compress {
        Compress::Codec(c) => Some(c),
        _ => None,
    };
    // The formats to try, best first.
    let full = full_format(ty, caps);
    let mut formats = vec![];
    match req.compress {
        _ if req.pack => formats.push(TexelFormat::Rgba8Unorm),
        Compress::Codec(c) => formats.push(TexelFormat::Block(c)),
        Compress::None | Compress::Auto => {
            formats.push(full);
            if full != TexelFormat::R8Unorm {
                formats.push(TexelFormat::R8Unorm);
            }
        }
    }
    if req.compress == Compress::Auto && !req.pack {
        let usable = |c: VolumeCodec| if mosaic { caps.has(c) } else { caps.has_3d(c) };
        if let Some(c) = [VolumeCodec::Bc4, VolumeCodec::Eac].into_iter().find(|&c| usable(c)) {
            formats.push(TexelFormat::Block(c));
        }
        formats.extend(
            [VolumeCodec::Astc6x6, VolumeCodec::Astc8x8].into_iter().filter(|&c| usable(c)).map(TexelFormat::Block),
        );
    }
    // The layout of a resolution in a format, or None where it does not fit the limits.
    let layout_of = |d: [u32; 3], f: TexelFormat| -> Option<VolumeLayout> {
        if mosaic {
            let ch = if f == TexelFormat::Rgba8Unorm { 4 } else { 1 };
            MosaicLayout::fit_with(d, caps.max_2d, caps.max_layers, f.block(), ch).map(VolumeLayout::Mosaic)
        } else {
            let s = texture_size(&VolumeLayout::Texture3d, d, f);
            s.iter().all(|&v| v <= caps.max_3d).then_some(VolumeLayout::Texture3d)
        }
    };
    let shrink = |f: [u32; 3]| [0, 1, 2].map(|i| dims[i].div_ceil(f[i]));
    // The smallest factors that fit the texture limits.
    let mut base = if mosaic {
        let mut f = [a, b, 1].map(|v| v.div_ceil(caps.max_2d.saturating_sub(2 + 8).max(1)).max(1));
        f[2] = 1;
        f
    } else {
        // Per axis, the smallest factor whose texture side (whole blocks in
        // x and y) is within the 3D limit, for the smallest format tried.
        let b = formats.last().map_or(1, |f| f.block());
        let max3 = caps.max_3d.max(b);
        [0, 1, 2].map(|i| {
            let block = if i < 2 { b } else { 1 };
            let mut f = dims[i].div_ceil(max3).max(1);
            while dims[i].div_ceil(f).div_ceil(block) * block > max3 {
                f += 1;
            }
            f
        })
    };
    let last = *formats.last().expect("one format at least");
    while layout_of(shrink(base), last).is_none() {
        if base[2] > 1 << 16 {
            return Err(format!("{a}×{b}×{c} does not fit a mosaic of {}² pages", caps.max_2d));
        }
        base[2] += 1;
    }
    // The first format that fits the budget at the limit's resolution…
    let at = |f: [u32; 3], fmt: TexelFormat| -> Option<(VolumeLayout, u64)> {
        let d = shrink(f);
        let l = layout_of(d, fmt)?;
        let s = texture_size(&l, d, fmt);
        Some((l, fmt.bytes(s[0], s[1], s[2])))
    };
    let mut chosen = None;
    for &fmt in &formats {
        if let Some((l, bytes)) = at(base, fmt)
            && bytes <= budget
        {
            chosen = Some((fmt, base, l, bytes));
            break;
        }
    }
    let mut notes = Vec::new();
    // …else the smallest format, downsampled further until it fits.
    let (format, factors, layout, bytes) = match chosen {
        Some(c) => c,
        None => {
            let mut k = 2;
            loop {
                let f = base.map(|v| v * k);
                if let Some((l, bytes)) = at(f, last)
                    && (bytes <= budget || shrink(f).iter().all(|&v| v == 1))
                {
                    break (last, f, l, bytes);
                }
                k += 1;
            }
        }
    };
    let d = shrink(factors);
    if factors != [1, 1, 1] {
        let limit = if factors != base {
            format!("the GPU memory budget of {}", mb(budget))
        } else if mosaic {
            format!("mosaic pages of {}² ({} at most)", caps.max_2d, caps.max_layers)
        } else {
            format!("3D textures of at most {} per axis", caps.max_3d)
        };
        notes.push(format!("downsampled {a}×{b}×{c} → {}×{}×{} to fit {limit} (tier {})", d[0], d[1], d[2], caps.tier));
    }
    let full_bytes = {
        let s = texture_size(&VolumeLayout::Texture3d, dims, full);
        full.bytes(s[0], s[1], s[2])
    };
    if format == TexelFormat::R16Unorm && ty == VoxelType::F32 {
        notes.push(
            "f32 voxels stored as R16Unorm (16 bits over the value range): R32Float is not filterable here".into(),
        );
    } else if format == TexelFormat::R16Float && ty.significant_bits() > 11 {
        notes.push(format!(
            "{ty} voxels stored as R16Float (11 bits over the value range): {} is not filterable here",
            if ty == VoxelType::F32 { "R32Float" } else { "R16Unorm" }
        ));
    } else if format == TexelFormat::Rgba8Unorm && ty != VoxelType::U8 {
        notes.push(format!("{ty} voxels quantized to 8 bits over the value range to pack four slices per RGBA texel"));
    } else if format == TexelFormat::R8Unorm && ty != VoxelType::U8 {
        notes.push(format!(
            "{ty} voxels quantized to 8 bits over the value range: {} at full precision is over the budget of {}",
            mb(full_bytes),
            mb(budget)
        ));
    }
    let size = texture_size(&layout, d, format);
    if let (TexelFormat::Block(codec), Compress::Auto) = (format, req.compress) {
        notes.push(format!(
            "compressed with {codec} to fit the GPU memory budget of {}: {} at full precision, {} at 8 bits",
            mb(budget),
            mb(full_bytes),
            mb(TexelFormat::R8Unorm.bytes(dims[0], dims[1], dims[2]))
        ));
    }
    if let TexelFormat::Block(codec) = format {
        let r8 = TexelFormat::R8Unorm.bytes(size[0], size[1], size[2]);
        let ratio = r8 as f64 / bytes as f64;
        let reason = if codec_asked.is_some() { "as asked".to_string() } else { format!("fits {}", mb(budget)) };
        why = format!("{why}; {codec}: {ratio:.2}:1 over 8 bits, {}, {reason}", mb(bytes));
    } else if format != full {
        why = format!("{why}; {}: {}, fits {}", format.name(), mb(bytes), mb(budget));
    }
    Ok(VolumePlan { layout, dims: d, factors, format, size, bytes, budget, choice: why, notes })
}

/// Encodes 8-bit slices into blocks and decodes them back (the CPU twin of
/// what the GPU samples). Implemented in `mobivis-bake`.
pub trait SliceCodec: Sync {
    /// The format.
    fn codec(&self) -> VolumeCodec;
    /// Encodes one `w × h` slice (rows top to bottom, `w` and `h` whole
    /// blocks) into blocks, rows of blocks top to bottom.
    fn encode(&self, texels: &[u8], w: u32, h: u32) -> Vec<u8>;
    /// Encodes several slices (an encoder may run them in parallel).
    fn encode_all(&self, slices: &[Vec<u8>], w: u32, h: u32) -> Vec<Vec<u8>> {
        slices.iter().map(|s| self.encode(s, w, h)).collect()
    }
    /// Decodes one slice's blocks to the values the sampler returns in
    /// [0, 1] (for RGB formats, the mean of R, G and B); `Err` with a reason
    /// on a wrong byte count.
    fn decode(&self, blocks: &[u8], w: u32, h: u32) -> Result<Vec<f32>, String>;
}

/// A volume's texels laid out for the GPU as [`VolumePlan`] says: what
/// `VolumeTexture::from_asset` uploads and `mobivis bake volume` writes.
#[derive(Debug, Clone, PartialEq)]
pub struct VolumeAsset {
    /// The plan it was built to.
    pub plan: VolumePlan,
    /// Spacing of the stored voxels (after downsampling).
    pub spacing: Vec3,
    /// Physical extent.
    pub extent: Vec3,
    /// Value range of the stored voxels.
    pub range: (f32, f32),
    /// `value = texel · scale + offset`, texel in [0, 1] for normalized and
    /// block formats.
    pub scale: f32,
    /// See [`Self::scale`].
    pub offset: f32,
    /// The voxels of the source before downsampling.
    pub source_dims: [u32; 3],
    /// Stored voxel index → patient (LPS, mm), as [`Volume::world`].
    pub world: Mat4,
    /// The texture's bytes: layers (3D slices or mosaic pages) one after
    /// the other, rows of texels (or of blocks) top to bottom.
    pub data: Vec<u8>,
}

/// The `(scale, offset)` of a format for voxels of `ty` over `range`.
pub fn value_mapping(format: TexelFormat, ty: VoxelType, range: (f32, f32)) -> (f32, f32) {
    let span = (range.1 - range.0).max(1e-20);
    match (format, ty) {
        (TexelFormat::R8Unorm | TexelFormat::Rgba8Unorm | TexelFormat::Block(_), VoxelType::U8) => (255.0, 0.0),
        (TexelFormat::R16Unorm, VoxelType::I16) => (65535.0, -32768.0),
        (TexelFormat::R16Unorm, VoxelType::U16) => (65535.0, 0.0),
        (TexelFormat::R32Float, _) => (1.0, 0.0),
        _ => (span, range.0),
    }
}

/// The texel bytes of `data` in an uncompressed `format`, or the 8-bit
/// quantized values for block formats.
fn texel_bytes(data: &VoxelData, format: TexelFormat, scale: f32, offset: f32) -> Vec<u8> {
    let n = data.len();
    let norm = |i: usize| (data.get(i) - offset) / scale;
    match (format, data) {
        (TexelFormat::R8Unorm | TexelFormat::Rgba8Unorm | TexelFormat::Block(_), VoxelData::U8(v)) => v.clone(),
        (TexelFormat::R8Unorm | TexelFormat::Rgba8Unorm | TexelFormat::Block(_), _) => {
            (0..n).map(|i| (norm(i) * 255.0).round().clamp(0.0, 255.0) as u8).collect()
        }
        (TexelFormat::R16Unorm, VoxelData::I16(v)) => {
            v.iter().flat_map(|&x| ((x as i32 + 32768) as u16).to_le_bytes()).collect()
        }
        (TexelFormat::R16Unorm, VoxelData::U16(v)) => v.iter().flat_map(|&x| x.to_le_bytes()).collect(),
        (TexelFormat::R16Unorm, _) => {
            (0..n).flat_map(|i| ((norm(i) * 65535.0).round().clamp(0.0, 65535.0) as u16).to_le_bytes()).collect()
        }
        (TexelFormat::R32Float, VoxelData::F32(v)) => v.iter().flat_map(|&x| x.to_le_bytes()).collect(),
        _ => (0..n).flat_map(|i| half::f16::from_f32(norm(i)).to_le_bytes()).collect(),
    }
}

/// Pads each `w × h` slice of `bytes` (`bpp` per texel) to `pw × ph`,
/// repeating the last column and row.
fn pad_slices(bytes: &[u8], [w, h, d]: [u32; 3], pw: u32, ph: u32, bpp: usize) -> Vec<u8> {
    let (w, h, pw, ph) = (w as usize, h as usize, pw as usize, ph as usize);
    let mut out = Vec::with_capacity(pw * ph * d as usize * bpp);
    for z in 0..d as usize {
        for y in 0..ph {
            let row = &bytes[((z * h + y.min(h - 1)) * w) * bpp..][..w * bpp];
            out.extend_from_slice(row);
            for _ in w..pw {
                out.extend_from_slice(&row[(w - 1) * bpp..]);
            }
        }
    }
    out
}

impl VolumeAsset {
    /// Builds the texels of `vol` for `plan` (made by [`plan_volume`] for
    /// its dims and type): downsamples, converts, lays out and — for a
    /// block format — compresses each layer with `codec`, which must be
    /// the plan's.
    pub fn build(vol: &Volume, plan: &VolumePlan, codec: Option<&dyn SliceCodec>) -> Result<VolumeAsset, String> {
        let small;
        let v = if plan.factors != [1, 1, 1] {
            small = vol.downsample(plan.factors);
            &small
        } else {
            vol
        };
        if v.dims() != plan.dims {
            return Err(format!("the plan is for {:?} voxels, the volume has {:?}", plan.dims, v.dims()));
        }
        let (scale, offset) = value_mapping(plan.format, v.voxel_type(), v.range());
        let texels = texel_bytes(v.data(), plan.format, scale, offset);
        // Bytes per voxel (a packed texel holds four).
        let bpp = match plan.format {
            TexelFormat::Rgba8Unorm => 1,
            f => f.texel_bytes().max(1) as usize,
        };
        let [sw, sh, layers] = plan.size;
        let laid = match plan.layout {
            VolumeLayout::Mosaic(m) => {
                let mut pages = m.arrange(&texels, bpp);
                pages.resize(sw as usize * sh as usize * layers as usize * bpp * m.channels as usize, 0);
                pages
            }
            VolumeLayout::Texture3d if (sw, sh) != (plan.dims[0], plan.dims[1]) => {
                pad_slices(&texels, plan.dims, sw, sh, bpp)
            }
            VolumeLayout::Texture3d => texels,
        };
        let data = match plan.format {
            TexelFormat::Block(want) => {
                let codec = codec.ok_or_else(|| format!("{want} needs an encoder"))?;
                if codec.codec() != want {
                    return Err(format!("the plan is {want}, the encoder {}", codec.codec()));
                }
                let one = sw as usize * sh as usize;
                let slices: Vec<Vec<u8>> = laid.chunks(one).map(<[u8]>::to_vec).collect();
                codec.encode_all(&slices, sw, sh).concat()
            }
            _ => laid,
        };
        if data.len() as u64 != plan.bytes {
            return Err(format!("built {} bytes, the plan says {}", data.len(), plan.bytes));
        }
        Ok(VolumeAsset {
            plan: plan.clone(),
            spacing: v.spacing(),
            extent: v.extent(),
            range: v.range(),
            scale,
            offset,
            source_dims: vol.dims(),
            world: v.world(),
            data,
        })
    }

    /// The values the GPU samples at the voxel centres, as an `F32` volume
    /// of the stored dims — the CPU twin of the texture (block formats
    /// decoded with `codec`).
    pub fn decode(&self, codec: Option<&dyn SliceCodec>) -> Result<Volume, String> {
        let p = &self.plan;
        let [sw, sh, layers] = p.size;
        let one = (sw * sh) as usize;
        let plane: Vec<f32> = match p.format {
            TexelFormat::Block(want) => {
                let codec = codec.filter(|c| c.codec() == want).ok_or_else(|| format!("{want} needs its decoder"))?;
                let per = want.slice_bytes(sw, sh) as usize;
                let mut out = Vec::with_capacity(one * layers as usize);
                for l in self.data.chunks(per) {
                    out.extend(codec.decode(l, sw, sh)?);
                }
                out
            }
            TexelFormat::R8Unorm | TexelFormat::Rgba8Unorm => self.data.iter().map(|&b| b as f32 / 255.0).collect(),
            TexelFormat::R16Unorm => {
                self.data.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]]) as f32 / 65535.0).collect()
            }
            TexelFormat::R16Float => {
                self.data.chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect()
            }
            TexelFormat::R32Float => {
                self.data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
            }
        };
        let [w, h, d] = p.dims;
        let ch = match p.layout {
            VolumeLayout::Mosaic(m) => m.channels.max(1) as usize,
            VolumeLayout::Texture3d => 1,
        };
        let mut out = Vec::with_capacity((w * h * d) as usize);
        for z in 0..d {
            let (layer, ox, oy) = match p.layout {
                VolumeLayout::Mosaic(m) => {
                    let (page, x, y) = m.origin(z);
                    (page, x + 1, y + 1)
                }
                VolumeLayout::Texture3d => (z, 0, 0),
            };
            let c = z as usize % ch;
            for y in 0..h {
                let row = layer as usize * one + ((oy + y) * sw + ox) as usize;
                out.extend((row..row + w as usize).map(|i| plane[i * ch + c] * self.scale + self.offset));
            }
        }
        Ok(Volume::new(p.dims, self.spacing, VoxelData::F32(out)).map_err(|e| e.to_string())?.with_world(self.world))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn caps() -> VolumeCaps {
        VolumeCaps {
            tier: "mobile".into(),
            max_3d: 256,
            max_2d: 2048,
            max_layers: 256,
            r16unorm: false,
            r32float: false,
            bc: false,
            etc2: true,
            astc: true,
            bc_3d: false,
            astc_3d: false,
            default_budget: 256 << 20,
        }
    }

    #[test]
    fn mosaic_tiles_fit_their_pages_with_borders_that_repeat_the_edge() {
        // The CT in WebGL2 pages: 3 pages (49 tiles of 258² fit one), the
        // 108 slices spread 36 to a page in 6 rows of 6.
        let m = MosaicLayout::fit([256, 256, 108], 2048, 256).unwrap();
        assert_eq!((m.tiles_x, m.per_page, m.pages, m.width, m.height), (6, 36, 3, 6 * 258, 6 * 258));
        // The MRI: 11 pages (30 tiles of 303 × 372 fit one), 29 to a page in 5 rows of 6.
        let m = MosaicLayout::fit([301, 370, 316], 2048, 256).unwrap();
        assert_eq!((m.tiles_x, m.per_page, m.pages), (6, 29, 11));
        assert!(m.pages * m.per_page >= 316 && (m.pages - 1) * m.per_page < 316);
        assert!(MosaicLayout::fit([2047, 8, 8], 2048, 256).is_none());
        // The frog in full-tier pages: 3 rows of 23 tiles, not 32 (one empty slot, not 28).
        let m = MosaicLayout::fit([500, 470, 136], 16384, 2048).unwrap();
        assert_eq!((m.tiles_x, m.per_page, m.pages, m.width, m.height), (23, 68, 2, 23 * 502, 3 * 472));
        assert!(MosaicLayout::fit([8, 8, 4096], 64, 100).is_none(), "114 pages of 36 tiles");
        // A 3 × 2 × 5 volume of distinct values, 2 tiles per row, 4 per page.
        // (Three per page, not four: two pages at least.)
        let m = MosaicLayout::fit([3, 2, 5], 10, 4).unwrap();
        assert_eq!((m.tiles_x, m.per_page, m.pages, m.width, m.height), (2, 3, 2, 10, 8));
        let one = MosaicLayout::fit([4, 4, 1], 64, 4).unwrap();
        assert_eq!((one.pages, mosaic_layers(&one)), (1, 2));
        let voxels: Vec<u8> = (0..30).collect();
        let out = m.arrange(&voxels, 1);
        assert_eq!(out.len(), 10 * 8 * 2);
        for z in 0..5u32 {
            let (page, ox, oy) = m.origin(z);
            for ty in 0..4u32 {
                for tx in 0..5u32 {
                    let (x, y) = (tx.saturating_sub(1).min(2), ty.saturating_sub(1).min(1));
                    let got = out[((page * 8 + oy + ty) * 10 + ox + tx) as usize];
                    assert_eq!(got, (z * 6 + y * 3 + x) as u8, "slice {z} tile texel ({tx}, {ty})");
                }
            }
        }
    }

    #[test]
    fn block_aligned_tiles_pad_with_the_edge() {
        // 5 × 3 slices: tiles of 7 × 5 padded to 8 × 8 for 4×4 blocks, 12 × 12 for 6×6.
        let m = MosaicLayout::fit_blocks([5, 3, 4], 64, 8, 4).unwrap();
        assert_eq!(m.stride, [8, 8]);
        assert_eq!((m.width % 4, m.height % 4), (0, 0));
        assert_eq!(MosaicLayout::fit_blocks([5, 3, 4], 64, 8, 6).unwrap().stride, [12, 6]);
        let voxels: Vec<u8> = (0..60).collect();
        let out = m.arrange(&voxels, 1);
        let (page, ox, oy) = m.origin(3);
        let pw = m.width as usize;
        let at = |tx: u32, ty: u32| out[(page * m.height + oy + ty) as usize * pw + (ox + tx) as usize];
        // The padding repeats the last column and row of slice 3.
        assert_eq!(at(7, 7), 3 * 15 + 2 * 5 + 4);
        assert_eq!(at(0, 7), 3 * 15 + 2 * 5);
        assert_eq!(at(1, 1), 3 * 15);
    }

    #[test]
    fn the_planner_prefers_full_precision_then_8_bits_then_blocks_then_downsampling() {
        let c = caps();
        let ct = [512, 512, 300];
        // 512 per axis is over the 3D limit: a mosaic, 16-bit as R16Float (150 MB) fits 256 MB.
        let p = plan_volume(&c, ct, VoxelType::I16, &VolumeRequest::default()).unwrap();
        assert!(matches!(p.layout, VolumeLayout::Mosaic(_)), "{}", p.choice);
        assert_eq!((p.format, p.factors), (TexelFormat::R16Float, [1, 1, 1]));
        // 100 MB: 8 bits (77 MB).
        let req = |mb: u64| VolumeRequest { budget: Some(mb << 20), ..Default::default() };
        let p = plan_volume(&c, ct, VoxelType::I16, &req(100)).unwrap();
        assert_eq!(p.format, TexelFormat::R8Unorm, "{}", p.choice);
        assert!(p.notes.iter().any(|n| n.contains("8 bits")), "{:?}", p.notes);
        // 50 MB: EAC (the adapter has no BC), 2:1 over 8 bits.
        let p = plan_volume(&c, ct, VoxelType::I16, &req(50)).unwrap();
        assert_eq!(p.format, TexelFormat::Block(VolumeCodec::Eac), "{}", p.choice);
        assert!(p.choice.contains("eac: 2.00:1") && p.choice.contains("fits 50 MB"), "{}", p.choice);
        // 25 MB: ASTC 8×8 at full resolution (21 MB).
        let p = plan_volume(&c, ct, VoxelType::I16, &req(25)).unwrap();
        assert_eq!((p.format, p.factors), (TexelFormat::Block(VolumeCodec::Astc8x8), [1, 1, 1]), "{}", p.choice);
        assert!(p.bytes <= 25 << 20);
        // 12 MB: nothing holds every voxel; at half resolution on every
        // axis 8 bits fit, in a 3D texture (the best texels for those voxels).
        let p = plan_volume(&c, ct, VoxelType::I16, &req(12)).unwrap();
        assert_eq!(
            (p.format, p.layout, p.factors),
            (TexelFormat::R8Unorm, VolumeLayout::Texture3d, [2, 2, 2]),
            "{}",
            p.choice
        );
        // 2 MB: ASTC 8×8 downsampled.
        let p = plan_volume(&c, ct, VoxelType::I16, &req(2)).unwrap();
        assert!(p.bytes <= 2 << 20 && p.factors[0] >= 2, "{p:?}");
        assert!(p.notes.iter().any(|n| n.contains("downsampled") && n.contains("budget")), "{:?}", p.notes);
        // The CT of the data folder on a phone in 4 MB: EAC at full
        // resolution in a mosaic (3D textures of blocks are missing), not
        // a downsampled 3D texture.
        let p = plan_volume(&c, [256, 256, 108], VoxelType::I16, &req(4)).unwrap();
        assert_eq!((p.format, p.factors), (TexelFormat::Block(VolumeCodec::Eac), [1, 1, 1]), "{}", p.choice);
        assert!(p.choice.starts_with("mosaic: it keeps more"), "{}", p.choice);
        // No compression in 50 MB: not even 8 bits hold every voxel (81 MB
        // as a mosaic); at half resolution the 3D texture keeps 16 bits.
        let none = VolumeRequest { compress: Compress::None, ..req(50) };
        let p = plan_volume(&c, ct, VoxelType::I16, &none).unwrap();
        assert_eq!((p.format, p.factors), (TexelFormat::R16Float, [2, 2, 2]), "{}", p.choice);
        assert!(p.bytes <= 50 << 20);
        // Without 3D textures, 8 bits at full resolution… and at 40 MB, downsampled.
        let flat = VolumeCaps { max_3d: 0, ..c.clone() };
        let p = plan_volume(&flat, ct, VoxelType::I16, &VolumeRequest { budget: Some(90 << 20), ..none }).unwrap();
        assert_eq!((p.format, p.factors), (TexelFormat::R8Unorm, [1, 1, 1]), "{}", p.choice);
        let p = plan_volume(&flat, ct, VoxelType::I16, &VolumeRequest { budget: Some(40 << 20), ..none }).unwrap();
        assert!(p.factors != [1, 1, 1] && p.bytes <= 40 << 20, "{}", p.choice);
        // A small volume: a 3D texture.
        let p = plan_volume(&c, [128, 128, 64], VoxelType::U8, &VolumeRequest::default()).unwrap();
        assert_eq!((p.layout, p.format), (VolumeLayout::Texture3d, TexelFormat::R8Unorm));
        // ETC2 has no 3D textures: an asked codec moves auto to the mosaic, and 3d refuses.
        let etc = VolumeRequest { compress: Compress::Codec(VolumeCodec::Etc2), ..Default::default() };
        let p = plan_volume(&c, [128, 128, 64], VoxelType::U8, &etc).unwrap();
        assert!(matches!(p.layout, VolumeLayout::Mosaic(m) if m.stride == [132, 132]), "{:?}", p.layout);
        assert!(
            plan_volume(&c, [128, 128, 64], VoxelType::U8, &VolumeRequest { path: VolumePath::Texture3d, ..etc })
                .is_err()
        );
        let bc = VolumeRequest { compress: Compress::Codec(VolumeCodec::Bc4), ..Default::default() };
        assert!(plan_volume(&c, [8, 8, 8], VoxelType::U8, &bc).unwrap_err().contains("does not sample"));
        // 256 voxels padded to 258 for 6×6 blocks is over a 3D limit of 256: downsampled.
        let astc3 = VolumeCaps { astc_3d: true, ..c.clone() };
        let req6 = VolumeRequest {
            path: VolumePath::Texture3d,
            compress: Compress::Codec(VolumeCodec::Astc6x6),
            ..Default::default()
        };
        let p = plan_volume(&astc3, [256, 256, 100], VoxelType::I16, &req6).unwrap();
        assert!(p.size.iter().all(|&s| s <= 256) && p.factors == [2, 2, 1], "{p:?}");
        let min = VolumeCaps { max_3d: 0, tier: "minimal".into(), ..c };
        let p = plan_volume(&min, [8, 8, 8], VoxelType::U8, &VolumeRequest::default()).unwrap();
        assert!(p.choice.starts_with("mosaic: the 'minimal' tier"), "{}", p.choice);
    }

    struct Identity;
    impl SliceCodec for Identity {
        fn codec(&self) -> VolumeCodec {
            VolumeCodec::Bc4
        }
        // "Blocks" of 8 bytes: the first byte of the block's 16 texels, repeated.
        fn encode(&self, t: &[u8], w: u32, h: u32) -> Vec<u8> {
            let mut out = vec![];
            for by in 0..h / 4 {
                for bx in 0..w / 4 {
                    out.extend([t[(by * 4 * w + bx * 4) as usize]; 8]);
                }
            }
            out
        }
        fn decode(&self, b: &[u8], w: u32, h: u32) -> Result<Vec<f32>, String> {
            Ok((0..w * h).map(|i| b[(((i / w) / 4 * (w / 4) + (i % w) / 4) * 8) as usize] as f32 / 255.0).collect())
        }
    }

    #[test]
    fn f32_voxels_take_sixteen_bits_over_their_range_without_r32float() {
        let dims = [5, 4, 3];
        let vals: Vec<f32> = (0..60).map(|i| (i as f32 * 0.731).sin() * 140.0 + 150.0).collect();
        let vol = Volume::new(dims, Vec3::ONE, VoxelData::F32(vals.clone())).unwrap();
        let (lo, hi) = vol.range();
        for (r16unorm, r32float, want, tol) in [
            (true, false, TexelFormat::R16Unorm, (hi - lo) / 65535.0 * 0.5 + 1e-4),
            (false, false, TexelFormat::R16Float, (hi - lo) / 2048.0),
            (true, true, TexelFormat::R32Float, 0.0),
        ] {
            let c = VolumeCaps { r16unorm, r32float, ..caps() };
            let req =
                VolumeRequest { path: VolumePath::Texture3d, compress: Compress::None, budget: None, pack: false };
            let p = plan_volume(&c, dims, VoxelType::F32, &req).unwrap();
            assert_eq!(p.format, want);
            assert_eq!(p.notes.iter().any(|n| n.contains("f32 voxels stored as")), want != TexelFormat::R32Float);
            let back = VolumeAsset::build(&vol, &p, None).unwrap().decode(None).unwrap();
            for (i, &v) in vals.iter().enumerate() {
                assert!((back.data().get(i) - v).abs() <= tol, "{want:?} {i}: {} vs {v}", back.data().get(i));
            }
        }
    }

    #[test]
    fn assets_decode_to_their_voxels() {
        let c = VolumeCaps { bc: true, bc_3d: true, ..caps() };
        let dims = [6, 5, 3];
        let vals: Vec<i16> = (0..90).map(|i| i * 37 - 1000).collect();
        let vol = Volume::new(dims, Vec3::ONE, VoxelData::I16(vals.clone())).unwrap();
        for path in [VolumePath::Texture3d, VolumePath::Mosaic] {
            for compress in [Compress::Auto, Compress::None] {
                let p =
                    plan_volume(&c, dims, VoxelType::I16, &VolumeRequest { path, compress, budget: None, pack: false })
                        .unwrap();
                let asset = VolumeAsset::build(&vol, &p, None).unwrap();
                let back = asset.decode(None).unwrap();
                for (i, &v) in vals.iter().enumerate() {
                    let tol = (3293.0 / 2048.0) as f32; // R16Float: 11 bits of the range
                    assert!((back.data().get(i) - v as f32).abs() <= tol, "{path:?} {i}");
                }
            }
            // Packed: four slices per tile, 8 bits over the range.
            if path == VolumePath::Mosaic {
                let req = VolumeRequest { path, compress: Compress::Auto, budget: None, pack: true };
                let p = plan_volume(&c, dims, VoxelType::I16, &req).unwrap();
                assert!(matches!(p.layout, VolumeLayout::Mosaic(m) if m.channels == 4 && m.pages * m.per_page == 1));
                assert_eq!(p.format, TexelFormat::Rgba8Unorm);
                let back = VolumeAsset::build(&vol, &p, None).unwrap().decode(None).unwrap();
                for (i, &v) in vals.iter().enumerate() {
                    assert!((back.data().get(i) - v as f32).abs() <= 3293.0 / 255.0 * 0.5 + 1e-2, "packed {i}");
                }
                let three = VolumeRequest { path: VolumePath::Texture3d, ..req };
                assert!(plan_volume(&c, dims, VoxelType::I16, &three).is_err());
            }
            // The block path: each block holds its first texel (the identity codec's rule).
            let bc = VolumeRequest { path, compress: Compress::Codec(VolumeCodec::Bc4), budget: None, pack: false };
            let p = plan_volume(&c, dims, VoxelType::I16, &bc).unwrap();
            assert_eq!(p.size[0] % 4, 0);
            let asset = VolumeAsset::build(&vol, &p, Some(&Identity)).unwrap();
            let back = asset.decode(Some(&Identity)).unwrap();
            let q = |x: u32, y: u32, z: u32| {
                let v = vals[((z * 5 + y) * 6 + x) as usize] as f32;
                ((v + 1000.0) / 3293.0 * 255.0).round() / 255.0 * 3293.0 - 1000.0
            };
            // Slice 1, voxel (0, 0): the first texel of its block — in the
            // mosaic the block starts at the tile's border (a copy of voxel (0, 0)).
            assert!((back.voxel(0, 0, 1) - q(0, 0, 1)).abs() < 1e-2, "{path:?}");
            assert!(VolumeAsset::build(&vol, &p, None).is_err());
        }
    }
}
