//! What a ray-cast frame binds besides the volume: the volume-shadow grid,
//! opaque geometry to composite with, the brick occupancy of empty-space
//! skipping and the transfer-function tables.

use mobivis_data::RaycastSettings;
use mobivis_data::raycast::{Backdrop, ShadowGrid};
use mobivis_gpu::{Gpu, GpuError, wgpu};

/// A volume-shadow grid on the GPU ([`ShadowGrid`]): an R8 3D texture of
/// the transmittance, read trilinearly, and its light.
#[derive(Debug)]
pub struct ShadowTexture {
    /// The transmittance.
    pub texture: wgpu::Texture,
    /// Unit direction toward the light, volume frame.
    pub light: glam::Vec3,
}

impl ShadowTexture {
    /// Uploads `g`; fails (not panics) where the tier has no 3D textures, on
    /// a grid over the device's 3D limit or of the wrong length.
    pub fn new(gpu: &Gpu, g: &ShadowGrid) -> Result<Self, GpuError> {
        if !gpu.tier().has_3d_textures() {
            return Err(GpuError::Unsupported(format!(
                "volume shadows need 3D textures, which tier {} has none of",
                gpu.tier()
            )));
        }
        let [x, y, z] = g.dims;
        if g.transmittance.len() != (x as usize) * (y as usize) * (z as usize) || x.min(y).min(z) == 0 {
            return Err(GpuError::Unsupported(format!(
                "a {x}×{y}×{z} shadow grid needs that many texels, not {}",
                g.transmittance.len()
            )));
        }
        let max = gpu.device.limits().max_texture_dimension_3d;
        if x.max(y).max(z) > max {
            return Err(GpuError::Unsupported(format!("a {x}×{y}×{z} shadow grid exceeds {max} per axis")));
        }
        let size = wgpu::Extent3d { width: x, height: y, depth_or_array_layers: z };
        let texture = gpu.scoped("volume shadow grid", || {
            gpu.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("volume shadow grid"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D3,
                format: wgpu::TextureFormat::R8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            })
        })?;
        gpu.queue.write_texture(
            texture.as_image_copy(),
            &g.transmittance,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(x), rows_per_image: Some(y) },
            size,
        );
        Ok(ShadowTexture { texture, light: g.light })
    }
}

/// Opaque geometry on the GPU for the ray caster to composite with
/// ([`Backdrop`]): linear depth (R32F, read with `textureLoad`) and colour
/// (RGBA8), at any resolution (read at the nearest texel).
#[derive(Debug)]
pub struct BackdropTexture {
    /// Linear depth along the view direction (`f32::MAX` where nothing is).
    pub depth: wgpu::Texture,
    /// Colour.
    pub color: wgpu::Texture,
}

impl BackdropTexture {
    /// Uploads `b`; fails (not panics) on a size the device does not take or
    /// arrays of the wrong length.
    pub fn new(gpu: &Gpu, b: &Backdrop) -> Result<Self, GpuError> {
        let n = b.width as usize * b.height as usize;
        if b.depth.len() != n || b.color.len() != n || n == 0 {
            return Err(GpuError::Unsupported(format!(
                "a {}×{} backdrop needs {n} depths and colours, not {} and {}",
                b.width,
                b.height,
                b.depth.len(),
                b.color.len()
            )));
        }
        let max = gpu.capabilities().max_texture_2d;
        if b.width > max || b.height > max {
            return Err(GpuError::Unsupported(format!("a {}×{} backdrop exceeds {max}²", b.width, b.height)));
        }
        let make = |label: &str, format| {
            gpu.scoped(label, || {
                gpu.device.create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d { width: b.width, height: b.height, depth_or_array_layers: 1 },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                    view_formats: &[],
                })
            })
        };
        let depth = make("backdrop depth", wgpu::TextureFormat::R32Float)?;
        let color = make("backdrop colour", wgpu::TextureFormat::Rgba8Unorm)?;
        let z: Vec<f32> = b.depth.iter().map(|&z| if z.is_finite() { z } else { f32::MAX }).collect();
        let extent = wgpu::Extent3d { width: b.width, height: b.height, depth_or_array_layers: 1 };
        let layout = |bpp: u32| wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(b.width * bpp),
            rows_per_image: None,
        };
        gpu.queue.write_texture(depth.as_image_copy(), bytemuck::cast_slice(&z), layout(4), extent);
        gpu.queue.write_texture(color.as_image_copy(), bytemuck::cast_slice(&b.color), layout(4), extent);
        Ok(BackdropTexture { depth, color })
    }
}

/// The brick occupancy of a volume on the GPU, for empty-space skipping:
/// an R8 texture of `bricks.x × (bricks.y · bricks.z)` texels, 255 where
/// rays must sample a brick. Rebuilt with [`Self::update`] whenever the
/// transfer function or the iso value changes.
#[derive(Debug)]
pub struct SkipTexture {
    /// The texture.
    pub texture: wgpu::Texture,
    /// Bricks per axis.
    pub bricks: [u32; 3],
    /// Brick side in voxels.
    pub brick: u32,
}

pub(crate) fn occupancy_texture(gpu: &Gpu, width: u32, height: u32) -> Result<wgpu::Texture, GpuError> {
    gpu.scoped("brick occupancy", || {
        gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("brick occupancy"),
            size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        })
    })
}

impl SkipTexture {
    /// The occupancy `occupancy` (one byte per brick, x fastest, as
    /// [`mobivis_data::bricks::BrickGrid::occupancy`] gives it) of `grid`.
    pub fn new(gpu: &Gpu, grid: &mobivis_data::bricks::BrickGrid, occupancy: &[u8]) -> Result<Self, GpuError> {
        let [x, y, z] = grid.dims;
        let max = gpu.device.limits().max_texture_dimension_2d;
        if x > max || y * z > max {
            return Err(GpuError::Unsupported(format!("a brick grid of {x}×{y}×{z} does not fit a {max}² texture")));
        }
        let t = SkipTexture { texture: occupancy_texture(gpu, x, y * z)?, bricks: grid.dims, brick: grid.brick };
        t.update(gpu, occupancy)?;
        Ok(t)
    }

    /// Uploads a new occupancy (after a transfer-function edit).
    pub fn update(&self, gpu: &Gpu, occupancy: &[u8]) -> Result<(), GpuError> {
        let [x, y, z] = self.bricks;
        if occupancy.len() != (x * y * z) as usize {
            return Err(GpuError::Unsupported(format!("{} occupancy bytes for {x}×{y}×{z} bricks", occupancy.len())));
        }
        let texels: Vec<u8> = occupancy.iter().map(|&o| if o != 0 { 255 } else { 0 }).collect();
        gpu.queue.write_texture(
            self.texture.as_image_copy(),
            &texels,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(x), rows_per_image: None },
            wgpu::Extent3d { width: x, height: y * z, depth_or_array_layers: 1 },
        );
        Ok(())
    }
}

/// The transfer function of a frame on the GPU ([`lut_table`]).
#[derive(Debug)]
pub struct TransferTables {
    /// The 1D table: a uniform buffer of [`LUT_SIZE`] RGBA `f32` entries
    /// (16 KB, within every tier's uniform-buffer limit). Read as an array —
    /// two loads and a lerp per sample, the CPU twin's `lut_lookup` exactly —
    /// it costs software rasterizers 12 % less per frame than two texel
    /// fetches (llvmpipe, the VTK wavelet at 900²).
    pub lut: wgpu::Buffer,
    /// The 2D function's table ([`mobivis_data::transfer2d::Table2d`]):
    /// RGBA32F premultiplied, value along x, gradient magnitude along y,
    /// read with four `textureLoad`s and the CPU twin's lerps; 2×2 and
    /// unused without a 2D function.
    pub table2d: wgpu::Texture,
    /// The 2D table's gradient magnitude of its top row (0 without one).
    pub gradient_max: f32,
}

/// The transfer-function tables of `settings` over the value `range`.
pub(crate) fn lut_table(gpu: &Gpu, range: (f32, f32), settings: &RaycastSettings) -> Result<TransferTables, GpuError> {
    use wgpu::util::DeviceExt;
    let lut = settings.lut(range);
    let entries: Vec<f32> = lut.iter().flatten().copied().collect();
    let lut = gpu.scoped("transfer-function table", || {
        gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("transfer-function table"),
            contents: bytemuck::cast_slice(&entries),
            usage: wgpu::BufferUsages::UNIFORM,
        })
    })?;
    let t2 = settings.table2d(range);
    let (w, h, texels, gradient_max) = match &t2 {
        Some(t) => (t.values as u32, t.gradients as u32, t.rgba.clone(), t.gradient_max),
        None => (2, 2, vec![[0.0f32; 4]; 4], 0.0),
    };
    let max = gpu.capabilities().max_texture_2d;
    if w > max || h > max {
        return Err(GpuError::Unsupported(format!("a {w}×{h} 2D transfer-function table exceeds {max}²")));
    }
    let size = wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 };
    let table2d = gpu.scoped("2D transfer-function table", || {
        gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("2D transfer-function table"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        })
    })?;
    gpu.queue.write_texture(
        table2d.as_image_copy(),
        bytemuck::cast_slice(&texels),
        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(w * 16), rows_per_image: None },
        size,
    );
    Ok(TransferTables { lut, table2d, gradient_max })
}
