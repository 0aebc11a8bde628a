//! The GPU twin of a volume: a 3D texture, or a mosaic of its slices in 2D
//! texture pages where 3D textures are missing or too small (Noguera et al.
//! 2012), in the best filterable format the tier allows, with the affine map
//! from texel values back to voxel values.

use glam::Vec3;
use mobivis_data::Volume;
use mobivis_data::gpu_volume::{
    Compress, SliceCodec, TexelFormat, VolumeAsset, VolumeCaps, VolumeCodec, VolumePlan, VolumeRequest, plan_volume,
};
pub use mobivis_data::gpu_volume::{MosaicLayout, VolumeLayout, VolumePath, mosaic_layers};
use mobivis_gpu::{Gpu, GpuError, Tier, wgpu};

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
    /// The texel format.
    pub texel_format: TexelFormat,
    /// The texture's width, height and depth (3D) or layers (mosaic).
    pub size: [u32; 3],
    /// Bytes of the texture.
    bytes: u64,
}

/// The default GPU memory budget of a volume texture per tier: a phone
/// browser's WebGL2 context (iOS Safari kills pages well below 1 GB) gets
/// 256 MB, the minimal tier 128 MB, desktop 2 GB. wgpu reports no memory
/// size, so these are fixed; `--gpu-memory` overrides them.
pub fn default_budget(tier: Tier) -> u64 {
    match tier {
        Tier::Minimal => 128 << 20,
        Tier::Mobile => 256 << 20,
        Tier::Full => 2048 << 20,
    }
}

/// What `gpu` offers a volume.
pub fn volume_caps(gpu: &Gpu) -> VolumeCaps {
    use wgpu::{Features as F, TextureFormat as T};
    let limits = gpu.device.limits();
    let feats = gpu.device.features();
    VolumeCaps {
        tier: gpu.tier().to_string(),
        max_3d: gpu.max_texture_3d(),
        max_2d: limits.max_texture_dimension_2d,
        max_layers: limits.max_texture_array_layers,
        r16unorm: gpu.is_filterable(T::R16Unorm),
        r32float: gpu.is_filterable(T::R32Float),
        bc: feats.contains(F::TEXTURE_COMPRESSION_BC),
        etc2: feats.contains(F::TEXTURE_COMPRESSION_ETC2),
        astc: feats.contains(F::TEXTURE_COMPRESSION_ASTC),
        // wgpu's GL backend advertises BC in 3D textures, but on llvmpipe
        // the blocks sample as garbage (15 dB against the CPU decoder,
        // where the same blocks in a 2D array and on Vulkan match at
        // 57+ dB): BC volumes on GL take the mosaic.
        bc_3d: feats.contains(F::TEXTURE_COMPRESSION_BC_SLICED_3D)
            && gpu.adapter.get_info().backend != wgpu::Backend::Gl,
        astc_3d: feats.contains(F::TEXTURE_COMPRESSION_ASTC_SLICED_3D),
        default_budget: default_budget(gpu.tier()),
    }
}

/// The wgpu format of a texel format.
pub fn wgpu_format(f: TexelFormat) -> wgpu::TextureFormat {
    use wgpu::{AstcBlock, AstcChannel, TextureFormat as T};
    let astc = |block| T::Astc { block, channel: AstcChannel::Unorm };
    match f {
        TexelFormat::R8Unorm => T::R8Unorm,
        TexelFormat::Rgba8Unorm => T::Rgba8Unorm,
        TexelFormat::R16Unorm => T::R16Unorm,
        TexelFormat::R16Float => T::R16Float,
        TexelFormat::R32Float => T::R32Float,
        TexelFormat::Block(VolumeCodec::Bc4) => T::Bc4RUnorm,
        TexelFormat::Block(VolumeCodec::Bc1) => T::Bc1RgbaUnorm,
        TexelFormat::Block(VolumeCodec::Etc2) => T::Etc2Rgb8Unorm,
        TexelFormat::Block(VolumeCodec::Eac) => T::EacR11Unorm,
        TexelFormat::Block(VolumeCodec::Astc4x4) => astc(AstcBlock::B4x4),
        TexelFormat::Block(VolumeCodec::Astc6x6) => astc(AstcBlock::B6x6),
        TexelFormat::Block(VolumeCodec::Astc8x8) => astc(AstcBlock::B8x8),
    }
}

/// Plans `vol` on `gpu` for `req` (see [`plan_volume`]).
pub fn plan(gpu: &Gpu, vol: &Volume, req: &VolumeRequest) -> Result<VolumePlan, GpuError> {
    plan_volume(&volume_caps(gpu), vol.dims(), vol.voxel_type(), req).map_err(GpuError::Unsupported)
}

impl VolumeTexture {
    /// Uploads `vol` as a 3D texture. Under the `mobile` tier volumes larger
    /// than the 3D limit (256) are box-downsampled to fit, and a note says
    /// so; under `minimal` this fails: that tier has no 3D textures (see
    /// [`Self::upload_path`] for the mosaic).
    pub fn upload(gpu: &Gpu, vol: &Volume) -> Result<Self, GpuError> {
        Self::upload_path(gpu, vol, VolumePath::Texture3d)
    }

    /// Uploads `vol` along `path`, uncompressed, under the tier's default
    /// budget ([`VolumePath::Auto`] chooses, and [`Self::choice`] says what
    /// and why). Block compression needs an encoder: see [`Self::upload_with`].
    pub fn upload_path(gpu: &Gpu, vol: &Volume, path: VolumePath) -> Result<Self, GpuError> {
        Self::upload_with(
            gpu,
            vol,
            &VolumeRequest { path, compress: Compress::None, budget: None, pack: false },
            &|_| None,
        )
    }

    /// Plans `vol` for `req`, builds its texels (block formats encoded with
    /// the codec `codecs` gives) and uploads them.
    pub fn upload_with(
        gpu: &Gpu,
        vol: &Volume,
        req: &VolumeRequest,
        codecs: &dyn Fn(VolumeCodec) -> Option<Box<dyn SliceCodec>>,
    ) -> Result<Self, GpuError> {
        let plan = plan(gpu, vol, req)?;
        let codec = match plan.format {
            TexelFormat::Block(c) => Some(codecs(c).ok_or_else(|| GpuError::Unsupported(format!("no {c} encoder")))?),
            _ => None,
        };
        let asset = VolumeAsset::build(vol, &plan, codec.as_deref()).map_err(GpuError::Unsupported)?;
        Self::from_asset(gpu, &asset)
    }

    /// Uploads the baked `asset` where this adapter samples its layout
    /// (its choice then reads `baked: …`), else plans `vol` — the asset's
    /// voxels — for `req` afresh, with a note saying why; `codecs` as for
    /// [`Self::upload_with`].
    pub fn from_asset_or_replan(
        gpu: &Gpu,
        asset: &VolumeAsset,
        vol: &Volume,
        req: &VolumeRequest,
        codecs: &dyn Fn(VolumeCodec) -> Option<Box<dyn SliceCodec>>,
    ) -> Result<Self, GpuError> {
        match Self::from_asset(gpu, asset) {
            Ok(mut t) => {
                t.choice = format!("baked: {}", t.choice);
                Ok(t)
            }
            Err(GpuError::Unsupported(why)) => {
                let mut t = Self::upload_with(gpu, vol, req, codecs)?;
                t.notes.insert(
                    0,
                    format!("the baked layout does not suit this adapter ({why}): re-planned from its voxels"),
                );
                Ok(t)
            }
            Err(e) => Err(e),
        }
    }

    /// Uploads a built or baked asset.
    pub fn from_asset(gpu: &Gpu, asset: &VolumeAsset) -> Result<Self, GpuError> {
        let plan = &asset.plan;
        let format = wgpu_format(plan.format);
        let mosaic = matches!(plan.layout, VolumeLayout::Mosaic(_));
        if !gpu.device.features().contains(format.required_features()) {
            return Err(GpuError::Unsupported(format!("this adapter does not sample {format:?} textures")));
        }
        if !mosaic && format.is_compressed() && !gpu.tier().has_3d_textures() {
            return Err(GpuError::Unsupported(format!("the '{}' tier has no 3D textures", gpu.tier())));
        }
        let [w, h, layers] = plan.size;
        let limits = gpu.device.limits();
        let fits = if mosaic {
            w.max(h) <= limits.max_texture_dimension_2d && layers <= limits.max_texture_array_layers
        } else {
            w.max(h).max(layers) <= gpu.max_texture_3d()
        };
        if !fits {
            return Err(GpuError::Unsupported(format!(
                "a {w}×{h}×{layers} {} is over this adapter's limits (2D {}, layers {}, 3D {})",
                if mosaic { "mosaic" } else { "3D texture" },
                limits.max_texture_dimension_2d,
                limits.max_texture_array_layers,
                gpu.max_texture_3d()
            )));
        }
        let size = wgpu::Extent3d { width: w, height: h, depth_or_array_layers: layers };
        let label = if mosaic { "volume mosaic" } else { "volume texture" };
        let dimension = if mosaic { wgpu::TextureDimension::D2 } else { wgpu::TextureDimension::D3 };
        let texture = gpu.scoped(label, || {
            gpu.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            })
        })?;
        let b = plan.format.block();
        let row_bytes = match plan.format {
            TexelFormat::Block(c) => (w / b) * c.block_bytes(),
            f => w * f.texel_bytes(),
        };
        if asset.data.len() as u64 != plan.bytes {
            return Err(GpuError::Unsupported(format!(
                "the volume asset has {} bytes of texels, its plan {}",
                asset.data.len(),
                plan.bytes
            )));
        }
        gpu.scoped("volume upload", || {
            gpu.queue.write_texture(
                texture.as_image_copy(),
                &asset.data,
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row_bytes), rows_per_image: Some(h / b) },
                size,
            )
        })?;
        let dim = if mosaic { wgpu::TextureViewDimension::D2Array } else { wgpu::TextureViewDimension::D3 };
        let view = texture.create_view(&wgpu::TextureViewDescriptor {
            label: Some("volume view"),
            dimension: Some(dim),
            ..Default::default()
        });
        let choice = match plan.layout {
            VolumeLayout::Mosaic(m) => format!(
                "{} ({} page{} of {}×{}, {} tiles each)",
                plan.choice,
                m.pages,
                if m.pages == 1 { "" } else { "s" },
                m.width,
                m.height,
                m.per_page
            ),
            VolumeLayout::Texture3d => plan.choice.clone(),
        };
        Ok(VolumeTexture {
            texture,
            view,
            dims: plan.dims,
            spacing: asset.spacing,
            extent: asset.extent,
            range: asset.range,
            encoding: TextureEncoding { format, scale: asset.scale, offset: asset.offset, bits: plan.format.bits() },
            notes: plan.notes.clone(),
            layout: plan.layout,
            choice,
            texel_format: plan.format,
            size: plan.size,
            bytes: plan.bytes,
        })
    }

    /// Bytes the texture occupies on the GPU.
    pub fn gpu_bytes(&self) -> u64 {
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_texel_format_maps_to_a_wgpu_format_of_its_size() {
        use mobivis_data::gpu_volume::{TexelFormat, VolumeCodec};
        let mut all = vec![
            TexelFormat::R8Unorm,
            TexelFormat::Rgba8Unorm,
            TexelFormat::R16Unorm,
            TexelFormat::R16Float,
            TexelFormat::R32Float,
        ];
        all.extend(VolumeCodec::ALL.map(TexelFormat::Block));
        for f in all {
            let w = super::wgpu_format(f);
            assert_eq!(w.block_dimensions(), (f.block(), f.block()), "{f:?}");
            assert_eq!(w.block_copy_size(None).unwrap() as u64, f.bytes(f.block(), f.block(), 1), "{f:?}");
        }
    }
}
