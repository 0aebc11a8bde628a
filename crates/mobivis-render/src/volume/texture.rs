//! The GPU twin of a volume: a 3D texture, or a mosaic of its slices in 2D
//! texture pages where 3D textures are missing or too small (Noguera et al.
//! 2012), in the best filterable format the tier allows, with the affine map
//! from texel values back to voxel values.

use glam::Vec3;
use mobivis_data::{Volume, VoxelData, VoxelType};
use mobivis_gpu::{Gpu, GpuError, wgpu};

/// How texel values map back to voxel values: `value = texel · scale + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextureEncoding {
    /// Texture format.
    pub format: wgpu::TextureFormat,
    /// Multiplier.
    pub scale: f32,
    /// Offset.
    pub offset: f32,
    /// Bits of precision kept per voxel.
    pub bits: u32,
}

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

/// How the slices of a `w × h × d` volume tile 2D pages: each slice is a
/// tile of `(w + 2) × (h + 2)` texels — the slice with a one-texel border
/// that repeats its edge, so bilinear filtering never reads a neighbour —
/// `tiles_x` to a row, `per_page` to a page, pages in a 2D array texture.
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
        let (tw, th) = (dims[0] + 2, dims[1] + 2);
        if dims.contains(&0) || tw > max_2d || th > max_2d {
            return None;
        }
        // At least two pages where there are two slices: wgpu's GL backend
        // makes a one-layer texture a plain 2D texture, which cannot be
        // viewed as an array (splitting costs no memory).
        let (cap_x, rows_max) = (max_2d / tw, max_2d / th);
        let most = (cap_x * rows_max).min(dims[2].div_ceil(2));
        let pages = dims[2].div_ceil(most);
        if pages > max_pages {
            return None;
        }
        // The slices spread evenly over the pages; as few rows as fit, each
        // as short as it can be (no empty slots beyond the last row's).
        let per_page = dims[2].div_ceil(pages);
        let rows = per_page.div_ceil(cap_x.min(per_page));
        let tiles_x = per_page.div_ceil(rows);
        Some(MosaicLayout { dims, tiles_x, per_page, width: tiles_x * tw, height: rows * th, pages })
    }

    /// Tile width and height in texels (the slice and its border).
    pub fn tile(&self) -> (u32, u32) {
        (self.dims[0] + 2, self.dims[1] + 2)
    }

    /// The page of slice `z` and the texel of its tile's corner (border included).
    pub fn origin(&self, z: u32) -> (u32, u32, u32) {
        let (tw, th) = self.tile();
        let (page, k) = (z / self.per_page, z % self.per_page);
        (page, (k % self.tiles_x) * tw, (k / self.tiles_x) * th)
    }

    /// Lays out `voxels` (`bpp` bytes each, x fastest) into the pages, one
    /// after the other, rows packed; texels outside every tile are zero.
    pub fn arrange(&self, voxels: &[u8], bpp: usize) -> Vec<u8> {
        let [w, h, d] = self.dims.map(|v| v as usize);
        let (tw, th) = (w + 2, h + 2);
        let (pw, ph) = (self.width as usize, self.height as usize);
        let mut out = vec![0u8; pw * ph * self.pages as usize * bpp];
        for z in 0..d {
            let (page, ox, oy) = self.origin(z as u32);
            let base = page as usize * pw * ph;
            for ty in 0..th {
                let y = ty.saturating_sub(1).min(h - 1);
                for tx in 0..tw {
                    let x = tx.saturating_sub(1).min(w - 1);
                    let src = ((z * h + y) * w + x) * bpp;
                    let dst = (base + (oy as usize + ty) * pw + ox as usize + tx) * bpp;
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
    /// One 3D texture.
    Texture3d,
    /// A mosaic of slices (the texture is a 2D array of its pages).
    Mosaic(MosaicLayout),
}

/// A volume on the GPU (`CpuVolume` is [`Volume`]).
#[derive(Debug)]
pub struct VolumeTexture {
    /// The 3D texture, or the 2D array texture of the mosaic's pages.
    pub texture: wgpu::Texture,
    /// Its view.
    pub view: wgpu::TextureView,
    /// Voxels per axis on the GPU (after any downsampling).
    pub dims: [u32; 3],
    /// Spacing on the GPU (after any downsampling).
    pub spacing: Vec3,
    /// Physical extent.
    pub extent: Vec3,
    /// Value range of the uploaded voxels.
    pub range: (f32, f32),
    /// Texel → value map.
    pub encoding: TextureEncoding,
    /// What the upload had to change, for the user (downsampling, precision).
    pub notes: Vec<String>,
    /// The texture layout.
    pub layout: VolumeLayout,
    /// The path taken and why, for the user.
    pub choice: String,
}

/// Picks the texture encoding for a voxel type on this device and tier:
/// 8-bit → R8Unorm; 16-bit → R16Unorm where it is filterable (full tier),
/// else R16Float over the normalized value range (11 significant bits);
/// float → R32Float where filterable, else R16Float.
pub fn choose_encoding(gpu: &Gpu, ty: VoxelType, range: (f32, f32)) -> TextureEncoding {
    use wgpu::TextureFormat as F;
    let span = (range.1 - range.0).max(1e-20);
    let half = TextureEncoding { format: F::R16Float, scale: span, offset: range.0, bits: 11 };
    match ty {
        VoxelType::U8 => TextureEncoding { format: F::R8Unorm, scale: 255.0, offset: 0.0, bits: 8 },
        VoxelType::I16 if gpu.is_filterable(F::R16Unorm) => {
            TextureEncoding { format: F::R16Unorm, scale: 65535.0, offset: -32768.0, bits: 16 }
        }
        VoxelType::U16 if gpu.is_filterable(F::R16Unorm) => {
            TextureEncoding { format: F::R16Unorm, scale: 65535.0, offset: 0.0, bits: 16 }
        }
        VoxelType::F32 if gpu.is_filterable(F::R32Float) => {
            TextureEncoding { format: F::R32Float, scale: 1.0, offset: 0.0, bits: 24 }
        }
        _ => half,
    }
}

fn encode(data: &VoxelData, enc: &TextureEncoding) -> Vec<u8> {
    use wgpu::TextureFormat as F;
    match (enc.format, data) {
        (F::R8Unorm, VoxelData::U8(v)) => v.clone(),
        (F::R16Unorm, VoxelData::I16(v)) => v.iter().flat_map(|&x| ((x as i32 + 32768) as u16).to_le_bytes()).collect(),
        (F::R16Unorm, VoxelData::U16(v)) => v.iter().flat_map(|&x| x.to_le_bytes()).collect(),
        (F::R32Float, VoxelData::F32(v)) => v.iter().flat_map(|&x| x.to_le_bytes()).collect(),
        _ => {
            let n = data.len();
            (0..n).flat_map(|i| half::f16::from_f32((data.get(i) - enc.offset) / enc.scale).to_le_bytes()).collect()
        }
    }
}

/// Downsampling factors that fit `dims` into `max` per axis.
pub fn fit_factors(dims: [u32; 3], max: u32) -> [u32; 3] {
    dims.map(|d| d.div_ceil(max.max(1)).max(1))
}

impl VolumeTexture {
    /// Uploads `vol` as a 3D texture. Under the `mobile` tier volumes larger
    /// than the 3D limit (256) are box-downsampled to fit, and a note says
    /// so; under `minimal` this fails: that tier has no 3D textures (see
    /// [`Self::upload_path`] for the mosaic).
    pub fn upload(gpu: &Gpu, vol: &Volume) -> Result<Self, GpuError> {
        Self::upload_path(gpu, vol, VolumePath::Texture3d)
    }

    /// Uploads `vol` along `path` ([`VolumePath::Auto`] chooses, and
    /// [`Self::choice`] says what and why).
    pub fn upload_path(gpu: &Gpu, vol: &Volume, path: VolumePath) -> Result<Self, GpuError> {
        let max3 = gpu.max_texture_3d();
        let limits = gpu.device.limits();
        let (max2, layers) = (limits.max_texture_dimension_2d, limits.max_texture_array_layers);
        let dims = vol.dims();
        let fits3 = max3 > 0 && dims.iter().all(|&d| d <= max3);
        let mosaic = MosaicLayout::fit(dims, max2, layers);
        let [a, b, c] = dims;
        let (use_mosaic, why) = match path {
            VolumePath::Texture3d => {
                if max3 == 0 {
                    return Err(GpuError::Unsupported(format!(
                        "the '{}' tier has no 3D textures: use the mosaic path (--path mosaic or auto)",
                        gpu.tier()
                    )));
                }
                (false, "3d: as asked".to_string())
            }
            VolumePath::Mosaic => (true, "mosaic: as asked".to_string()),
            VolumePath::Auto if fits3 => (false, format!("3d: {a}×{b}×{c} fits 3D textures of {max3} per axis")),
            VolumePath::Auto if max3 == 0 => (true, format!("mosaic: the '{}' tier has no 3D textures", gpu.tier())),
            VolumePath::Auto if mosaic.is_some() => (
                true,
                format!(
                    "mosaic: {a}×{b}×{c} is over the 3D limit of {max3} per axis, and its slices fit 2D pages of {max2}"
                ),
            ),
            VolumePath::Auto => (false, format!("3d: {a}×{b}×{c} fits neither path; downsampled to {max3} per axis")),
        };
        let mut notes = Vec::new();
        // Downsampling factors: to the 3D limit, or until the mosaic fits.
        let factors = if use_mosaic {
            let mut f = fit_factors([a, b, 1], max2.saturating_sub(2).max(1));
            f[2] = 1;
            while MosaicLayout::fit([a.div_ceil(f[0]), b.div_ceil(f[1]), c.div_ceil(f[2])], max2, layers).is_none() {
                if f[2] > 1 << 16 {
                    return Err(GpuError::Unsupported(format!("{a}×{b}×{c} does not fit a mosaic of {max2}² pages")));
                }
                f[2] += 1;
            }
            f
        } else {
            fit_factors(dims, max3)
        };
        let small;
        let vol = if factors != [1, 1, 1] {
            small = vol.downsample(factors);
            let [x, y, z] = small.dims();
            let limit = if use_mosaic {
                format!("mosaic pages of {max2}² ({layers} at most)")
            } else {
                format!("3D textures of at most {max3} per axis")
            };
            notes.push(format!("downsampled {a}×{b}×{c} → {x}×{y}×{z} to fit {limit} (tier {})", gpu.tier()));
            &small
        } else {
            vol
        };
        let enc = choose_encoding(gpu, vol.voxel_type(), vol.range());
        let bits_in = vol.voxel_type().significant_bits();
        if enc.bits < bits_in {
            notes.push(format!(
                "{} voxels stored as {:?} ({} bits over the value range): {:?} is not filterable here",
                vol.voxel_type(),
                enc.format,
                enc.bits,
                if vol.voxel_type() == VoxelType::F32 {
                    wgpu::TextureFormat::R32Float
                } else {
                    wgpu::TextureFormat::R16Unorm
                }
            ));
        }
        let d = vol.dims();
        let bytes = encode(vol.data(), &enc);
        let bpp = enc.format.block_copy_size(None).unwrap_or(1);
        let (layout, size, dimension, bytes, row) = if use_mosaic {
            let m = MosaicLayout::fit(d, max2, layers).expect("the factors make it fit");
            let size = wgpu::Extent3d { width: m.width, height: m.height, depth_or_array_layers: mosaic_layers(&m) };
            let mut paged = m.arrange(&bytes, bpp as usize);
            paged.resize((m.width * m.height * mosaic_layers(&m) * bpp) as usize, 0);
            (VolumeLayout::Mosaic(m), size, wgpu::TextureDimension::D2, paged, (m.width, m.height))
        } else {
            let size = wgpu::Extent3d { width: d[0], height: d[1], depth_or_array_layers: d[2] };
            (VolumeLayout::Texture3d, size, wgpu::TextureDimension::D3, bytes, (d[0], d[1]))
        };
        let label = if use_mosaic { "volume mosaic" } else { "volume texture" };
        let texture = gpu.scoped(label, || {
            gpu.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension,
                format: enc.format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            })
        })?;
        gpu.scoped("volume upload", || {
            gpu.queue.write_texture(
                texture.as_image_copy(),
                &bytes,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row.0 * bpp),
                    rows_per_image: Some(row.1),
                },
                size,
            )
        })?;
        let dim = if use_mosaic { wgpu::TextureViewDimension::D2Array } else { wgpu::TextureViewDimension::D3 };
        let view = texture.create_view(&wgpu::TextureViewDescriptor {
            label: Some("volume view"),
            dimension: Some(dim),
            ..Default::default()
        });
        let choice = match layout {
            VolumeLayout::Mosaic(m) => format!(
                "{why} ({} page{} of {}×{}, {} tiles each)",
                m.pages,
                if m.pages == 1 { "" } else { "s" },
                m.width,
                m.height,
                m.per_page
            ),
            VolumeLayout::Texture3d => why,
        };
        Ok(VolumeTexture {
            texture,
            view,
            dims: d,
            spacing: vol.spacing(),
            extent: vol.extent(),
            range: vol.range(),
            encoding: enc,
            notes,
            layout,
            choice,
        })
    }

    /// Bytes the texture occupies on the GPU.
    pub fn gpu_bytes(&self) -> u64 {
        let bpp = self.encoding.format.block_copy_size(None).unwrap_or(1) as u64;
        match self.layout {
            VolumeLayout::Texture3d => self.dims.iter().map(|&d| d as u64).product::<u64>() * bpp,
            VolumeLayout::Mosaic(m) => m.width as u64 * m.height as u64 * mosaic_layers(&m) as u64 * bpp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn factors_fit_the_limit() {
        assert_eq!(fit_factors([512, 256, 100], 256), [2, 1, 1]);
        assert_eq!(fit_factors([257, 1, 600], 256), [2, 1, 3]);
    }
}
