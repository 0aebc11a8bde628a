//! Baked GPU-ready volumes: `NAME.mvol/`, a folder of
//!
//! - `manifest.json`: the source geometry (dims, spacing, voxel type, value
//!   range, world matrix), the stored dims and downsampling factors, the
//!   layout (`3d`, or `mosaic` with its tiles and pages), the texel format
//!   and value mapping (`value = texel · scale + offset`), the choice and
//!   notes of the planner, and the texels' byte count and FNV-1a 64 hash;
//! - `texels.ktx2`: the texture, one level, no supercompression — a 3D
//!   texture (`pixelDepth` = slices) or a 2D array of mosaic pages
//!   (`layerCount` = pages), in the Vulkan format of the texel format
//!   (`R8_UNORM`, `BC4_UNORM_BLOCK`, `EAC_R11_UNORM_BLOCK`,
//!   `ASTC_6x6_UNORM_BLOCK`, …), so a phone or browser uploads it as is.
//!
//! [`write_mvol`] writes the folder beside its destination and swaps it in
//! with renames (an existing destination must itself be an `.mvol`);
//! [`read_mvol`] validates every field and the hash, so a truncated or
//! corrupted asset is an error naming the file and the problem.

use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3};
use mobivis_data::VoxelType;
use mobivis_data::gpu_volume::{MosaicLayout, TexelFormat, VolumeAsset, VolumeCodec, VolumeLayout, VolumePlan};
use serde::{Deserialize, Serialize};

use crate::IoError;
use crate::ktx2_write::{assemble, lcm};

/// The manifest's `format` value.
pub const MVOL_FORMAT: &str = "mobivis-volume";
/// The manifest version this build writes and reads.
pub const MVOL_VERSION: u32 = 1;
/// Largest manifest read.
const MAX_MANIFEST: u64 = 1 << 20;
/// Largest texel file read.
const MAX_TEXELS: u64 = 16 << 30;

/// What a baked volume says about its source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MvolSource {
    /// The input's file name.
    pub name: String,
    /// Voxels per axis.
    pub dims: [u32; 3],
    /// Voxel type (`u8`, `i16`, `u16`, `f32`).
    pub voxel_type: String,
    /// Spacing in mm.
    pub spacing: [f32; 3],
    /// Value range.
    pub range: [f32; 2],
    /// Voxel index → patient (LPS, mm), column-major.
    pub world: [f32; 16],
}

#[derive(Debug, Serialize, Deserialize)]
struct Stored {
    dims: [u32; 3],
    world: [f32; 16],
    factors: [u32; 3],
    spacing: [f32; 3],
    extent: [f32; 3],
    range: [f32; 2],
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Layout {
    #[serde(rename = "3d")]
    Texture3d,
    Mosaic {
        tiles_x: u32,
        per_page: u32,
        page_width: u32,
        page_height: u32,
        pages: u32,
        stride: [u32; 2],
        channels: u32,
    },
}

#[derive(Debug, Serialize, Deserialize)]
struct Value {
    scale: f32,
    offset: f32,
    bits: u32,
}

#[derive(Debug, Serialize, Deserialize)]
struct Texels {
    file: String,
    vk_format: u32,
    size: [u32; 3],
    bytes: u64,
    fnv1a64: String,
}

#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    format: String,
    version: u32,
    source: MvolSource,
    stored: Stored,
    layout: Layout,
    texel_format: String,
    value: Value,
    texels: Texels,
    budget: u64,
    choice: String,
    notes: Vec<String>,
}

/// FNV-1a, 64 bits.
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// The Vulkan format of a texel format.
pub fn vk_format(f: TexelFormat) -> ktx2::Format {
    use ktx2::Format as K;
    match f {
        TexelFormat::R8Unorm => K::R8_UNORM,
        TexelFormat::Rgba8Unorm => K::R8G8B8A8_UNORM,
        TexelFormat::R16Unorm => K::R16_UNORM,
        TexelFormat::R16Float => K::R16_SFLOAT,
        TexelFormat::R32Float => K::R32_SFLOAT,
        TexelFormat::Block(c) => match c {
            VolumeCodec::Bc4 => K::BC4_UNORM_BLOCK,
            VolumeCodec::Bc1 => K::BC1_RGBA_UNORM_BLOCK,
            VolumeCodec::Etc2 => K::ETC2_R8G8B8_UNORM_BLOCK,
            VolumeCodec::Eac => K::EAC_R11_UNORM_BLOCK,
            VolumeCodec::Astc4x4 => K::ASTC_4x4_UNORM_BLOCK,
            VolumeCodec::Astc6x6 => K::ASTC_6x6_UNORM_BLOCK,
            VolumeCodec::Astc8x8 => K::ASTC_8x8_UNORM_BLOCK,
        },
    }
}

fn texel_format_named(name: &str) -> Option<TexelFormat> {
    let plain = [
        TexelFormat::R8Unorm,
        TexelFormat::Rgba8Unorm,
        TexelFormat::R16Unorm,
        TexelFormat::R16Float,
        TexelFormat::R32Float,
    ];
    plain.into_iter().chain(VolumeCodec::ALL.map(TexelFormat::Block)).find(|f| f.name() == name)
}

/// The KTX2 file of an asset's texels.
fn ktx2_of(asset: &VolumeAsset) -> Result<Vec<u8>, String> {
    let p = &asset.plan;
    let format = vk_format(p.format);
    let (basic, type_size) =
        ktx2::dfd::Basic::from_format(format).map_err(|e| format!("no KTX2 descriptor for {format:?}: {e:?}"))?;
    let body = basic.to_vec();
    let block_size = 8 + body.len() as u32;
    let mut dfd = Vec::with_capacity(12 + body.len());
    for w in [4 + block_size, 0, 2 | block_size << 16] {
        dfd.extend(w.to_le_bytes());
    }
    dfd.extend(body);
    let [w, h, l] = p.size;
    let (depth, layers) = match p.layout {
        VolumeLayout::Texture3d => (l, 0),
        VolumeLayout::Mosaic(_) => (0, l),
    };
    let unit = match p.format {
        TexelFormat::Block(c) => c.block_bytes(),
        f => f.texel_bytes(),
    };
    let header = [format.value(), type_size, w, h, depth, layers, 1, 1, 0];
    Ok(assemble(header, &dfd, lcm(unit as usize, 4), std::slice::from_ref(&asset.data)))
}

/// Writes `asset` (baked from `source`) as the folder `path` (conventionally
/// `NAME.mvol`); returns the bytes written. The folder is written beside
/// `path` and renamed into place, so readers never see half an asset; an
/// existing `path` must be an `.mvol` folder (it is replaced).
pub fn write_mvol(path: &Path, asset: &VolumeAsset, source: &MvolSource) -> Result<u64, IoError> {
    if path.is_file() || (path.is_dir() && !path.join("manifest.json").is_file()) {
        return Err(IoError::invalid_argument(path, "exists and is not a baked volume (.mvol folder): not replaced"));
    }
    let p = &asset.plan;
    let ktx = ktx2_of(asset).map_err(|e| IoError::invalid_argument(path, e))?;
    let layout = match p.layout {
        VolumeLayout::Texture3d => Layout::Texture3d,
        VolumeLayout::Mosaic(m) => Layout::Mosaic {
            tiles_x: m.tiles_x,
            per_page: m.per_page,
            page_width: m.width,
            page_height: m.height,
            pages: m.pages,
            stride: m.stride,
            channels: m.channels,
        },
    };
    let manifest = Manifest {
        format: MVOL_FORMAT.into(),
        version: MVOL_VERSION,
        source: source.clone(),
        stored: Stored {
            dims: p.dims,
            world: asset.world.to_cols_array(),
            factors: p.factors,
            spacing: asset.spacing.to_array(),
            extent: asset.extent.to_array(),
            range: [asset.range.0, asset.range.1],
        },
        layout,
        texel_format: p.format.name(),
        value: Value { scale: asset.scale, offset: asset.offset, bits: p.format.bits() },
        texels: Texels {
            file: "texels.ktx2".into(),
            vk_format: vk_format(p.format).value(),
            size: p.size,
            bytes: p.bytes,
            fnv1a64: format!("{:016x}", fnv1a64(&asset.data)),
        },
        budget: p.budget,
        choice: p.choice.clone(),
        notes: p.notes.clone(),
    };
    let json = serde_json::to_string_pretty(&manifest).expect("the manifest serializes");
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "volume.mvol".into());
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    let result = (|| {
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir(&tmp).map_err(|e| IoError::os(&tmp, "create", e))?;
        crate::atomic_write(&tmp.join("texels.ktx2"), &ktx)?;
        crate::atomic_write(&tmp.join("manifest.json"), json.as_bytes())?;
        if path.exists() {
            std::fs::rename(path, &old).map_err(|e| IoError::os(path, "rename", e))?;
        }
        std::fs::rename(&tmp, path).map_err(|e| IoError::os(path, "rename", e))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
        if old.exists() && !path.exists() {
            let _ = std::fs::rename(&old, path);
        }
    }
    result.map(|()| (ktx.len() + json.len()) as u64)
}

/// Whether `path` looks like a baked volume (an `.mvol` folder or its manifest).
pub fn is_mvol(path: &Path) -> bool {
    let dir = mvol_dir(path);
    dir.extension().is_some_and(|e| e.eq_ignore_ascii_case("mvol"))
        || crate::source::is_file(&dir.join("manifest.json")) && crate::source::exists(&dir.join("texels.ktx2"))
}

fn mvol_dir(path: &Path) -> PathBuf {
    if path.file_name().is_some_and(|n| n == "manifest.json") {
        path.parent().unwrap_or(Path::new(".")).to_path_buf()
    } else {
        path.to_path_buf()
    }
}

/// Reads a baked volume (the `.mvol` folder or its `manifest.json`): the
/// asset, ready to upload, and what it says about its source.
pub fn read_mvol(path: &Path) -> Result<(VolumeAsset, MvolSource), IoError> {
    let dir = mvol_dir(path);
    let mpath = dir.join("manifest.json");
    if !crate::source::is_dir(&dir) {
        return Err(IoError::not_found(path, "no such baked volume (.mvol folder)"));
    }
    let text = crate::source::read_whole(&mpath, MAX_MANIFEST)?;
    let m: Manifest = serde_json::from_slice(&text)
        .map_err(|e| IoError::malformed(&mpath, format!("not a mobivis volume manifest: {e}")))?;
    let bad = |d: String| IoError::malformed(&mpath, d);
    if m.format != MVOL_FORMAT {
        return Err(bad(format!("format is '{}', not '{MVOL_FORMAT}'", m.format)));
    }
    if m.version != MVOL_VERSION {
        return Err(IoError::unsupported(&mpath, format!("version {} (this build reads {MVOL_VERSION})", m.version)));
    }
    let format =
        texel_format_named(&m.texel_format).ok_or_else(|| bad(format!("unknown texel format '{}'", m.texel_format)))?;
    if vk_format(format).value() != m.texels.vk_format {
        return Err(bad(format!("vk_format {} does not match texel format {}", m.texels.vk_format, m.texel_format)));
    }
    let st = &m.stored;
    let [w, h, l] = m.texels.size;
    if st.dims.contains(&0) || st.dims.iter().any(|&d| d > 1 << 16) || st.factors.contains(&0) {
        return Err(bad(format!("stored dims {:?} / factors {:?} out of range", st.dims, st.factors)));
    }
    let b = format.block();
    if [w, h, l].contains(&0) || w % b != 0 || h % b != 0 || w > 1 << 16 || h > 1 << 16 || l > 1 << 16 {
        return Err(bad(format!("texture size {w}×{h}×{l} is not whole {b}×{b} blocks within 65536")));
    }
    let layout = match m.layout {
        Layout::Texture3d => {
            if (w, h, l) != (st.dims[0].div_ceil(b) * b, st.dims[1].div_ceil(b) * b, st.dims[2]) {
                return Err(bad(format!("a 3D texture of {w}×{h}×{l} cannot hold {:?} voxels", st.dims)));
            }
            VolumeLayout::Texture3d
        }
        Layout::Mosaic { tiles_x, per_page, page_width, page_height, pages, stride, channels } => {
            let ml = MosaicLayout {
                dims: st.dims,
                tiles_x,
                per_page,
                width: page_width,
                height: page_height,
                pages,
                stride,
                channels,
            };
            let rows = per_page.div_ceil(tiles_x.max(1));
            let ok = tiles_x > 0
                && stride[0] >= st.dims[0] + 2
                && stride[1] >= st.dims[1] + 2
                && stride[0] % b == 0
                && stride[1] % b == 0
                && tiles_x as u64 * stride[0] as u64 <= page_width as u64
                && rows as u64 * stride[1] as u64 <= page_height as u64
                && (channels == 4) == (format == TexelFormat::Rgba8Unorm)
                && (channels == 1 || channels == 4)
                && pages as u64 * per_page as u64 * channels as u64 >= st.dims[2] as u64
                && (page_width, page_height, pages.max(2)) == (w, h, l);
            if !ok {
                return Err(bad(format!("mosaic layout {ml:?} does not hold {:?} voxels in {w}×{h}×{l}", st.dims)));
            }
            VolumeLayout::Mosaic(ml)
        }
    };
    let bytes = format.bytes(w, h, l);
    if bytes != m.texels.bytes {
        return Err(bad(format!(
            "texels.bytes is {}, a {w}×{h}×{l} {} texture has {bytes}",
            m.texels.bytes, m.texel_format
        )));
    }
    if m.texels.file.contains(['/', '\\']) || m.texels.file.starts_with('.') {
        return Err(bad(format!("texels.file '{}' must be a file name inside the folder", m.texels.file)));
    }
    let kpath = dir.join(&m.texels.file);
    let file = crate::source::read_whole(&kpath, MAX_TEXELS.min(bytes + (1 << 20)))?;
    let reader = crate::ktx2_read::parse(&kpath, &file)?;
    let kh = reader.header();
    let (depth, layers) = match layout {
        VolumeLayout::Texture3d => (l, 0),
        VolumeLayout::Mosaic(_) => (0, l),
    };
    if kh.format != Some(vk_format(format))
        || (kh.pixel_width, kh.pixel_height, kh.pixel_depth, kh.layer_count) != (w, h, depth, layers)
        || kh.level_count != 1
        || kh.supercompression_scheme.is_some()
    {
        return Err(IoError::malformed(&kpath, "header does not match the manifest (format, size, layers or levels)"));
    }
    let level = reader.levels().next().ok_or_else(|| IoError::truncated(&kpath, "no texel level"))?;
    if level.data.len() as u64 != bytes {
        return Err(IoError::truncated(
            &kpath,
            format!("holds {} bytes of texels, the manifest says {bytes}", level.data.len()),
        ));
    }
    let hash = format!("{:016x}", fnv1a64(level.data));
    if hash != m.texels.fnv1a64 {
        return Err(IoError::malformed(
            &kpath,
            format!("texels are corrupted (FNV-1a {hash}, the manifest says {})", m.texels.fnv1a64),
        ));
    }
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if !finite(&st.world) || Mat4::from_cols_array(&st.world).determinant().abs() < 1e-12 {
        return Err(bad("the stored world matrix is not finite and invertible".into()));
    }
    if !finite(&st.spacing) || !finite(&st.extent) || !finite(&st.range) || !finite(&[m.value.scale, m.value.offset]) {
        return Err(bad("non-finite spacing, extent, range or value mapping".into()));
    }
    if st.spacing.iter().any(|&s| s <= 0.0) {
        return Err(bad(format!("spacing {:?} must be positive", st.spacing)));
    }
    if ![VoxelType::U8, VoxelType::I16, VoxelType::U16, VoxelType::F32].iter().any(|t| t.name() == m.source.voxel_type)
    {
        return Err(bad(format!("unknown source voxel type '{}'", m.source.voxel_type)));
    }
    let plan = VolumePlan {
        layout,
        dims: st.dims,
        factors: st.factors,
        format,
        size: [w, h, l],
        bytes,
        budget: m.budget,
        choice: m.choice,
        notes: m.notes,
    };
    let asset = VolumeAsset {
        plan,
        spacing: Vec3::from_array(st.spacing),
        extent: Vec3::from_array(st.extent),
        range: (st.range[0], st.range[1]),
        scale: m.value.scale,
        offset: m.value.offset,
        source_dims: m.source.dims,
        world: Mat4::from_cols_array(&st.world),
        data: level.data.to_vec(),
    };
    Ok((asset, m.source))
}

impl MvolSource {
    /// The source's world matrix.
    pub fn world(&self) -> Mat4 {
        Mat4::from_cols_array(&self.world)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mobivis_data::gpu_volume::{Compress, VolumeCaps, VolumePath, VolumeRequest, plan_volume};
    use mobivis_data::{Volume, VoxelData};

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mobivis-mvol-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn asset(path: VolumePath, compress: Compress) -> (VolumeAsset, MvolSource) {
        let dims = [7, 5, 6];
        let vals: Vec<i16> = (0..210).map(|i| (i * 53 % 400) as i16 - 100).collect();
        let vol = Volume::new(dims, Vec3::new(0.5, 0.5, 2.0), VoxelData::I16(vals)).unwrap();
        let caps = VolumeCaps::target("phone").unwrap();
        let plan =
            plan_volume(&caps, dims, vol.voxel_type(), &VolumeRequest { path, compress, budget: None, pack: false })
                .unwrap();
        let a = VolumeAsset::build(&vol, &plan, None).unwrap();
        let src = MvolSource {
            name: "t.nrrd".into(),
            dims,
            voxel_type: "i16".into(),
            spacing: [0.5, 0.5, 2.0],
            range: [-100.0, 299.0],
            world: vol.world().to_cols_array(),
        };
        (a, src)
    }

    #[test]
    fn baked_volumes_read_back_as_written() {
        let dir = scratch("roundtrip");
        for path in [VolumePath::Texture3d, VolumePath::Mosaic] {
            let (a, src) = asset(path, Compress::Auto);
            let out = dir.join(format!("{path:?}.mvol"));
            write_mvol(&out, &a, &src).unwrap();
            // Written twice: replaced, no partial or old folders left beside it.
            write_mvol(&out, &a, &src).unwrap();
            assert!(is_mvol(&out) && is_mvol(&out.join("manifest.json")));
            let (b, s2) = read_mvol(&out).unwrap();
            assert_eq!(b, a, "{path:?}");
            assert_eq!(s2, src);
            // The texels are a KTX2 another reader accepts, in the plan's format.
            let bytes = std::fs::read(out.join("texels.ktx2")).unwrap();
            let r = ktx2::Reader::new(&bytes[..]).unwrap();
            assert_eq!(r.header().format, Some(vk_format(a.plan.format)));
        }
        let names: Vec<String> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        assert!(names.iter().all(|n| n.ends_with(".mvol")), "{names:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn corrupted_or_truncated_assets_are_clear_errors() {
        let dir = scratch("corrupt");
        let (a, src) = asset(VolumePath::Mosaic, Compress::None);
        let good = dir.join("good.mvol");
        write_mvol(&good, &a, &src).unwrap();
        let copy = |name: &str| {
            let d = dir.join(name);
            std::fs::create_dir_all(&d).unwrap();
            for f in ["manifest.json", "texels.ktx2"] {
                std::fs::copy(good.join(f), d.join(f)).unwrap();
            }
            d
        };
        let check = |d: &Path, want: &str| {
            let e = read_mvol(d).unwrap_err();
            let msg = e.to_string();
            assert!(e.is_bad_input(), "{msg}");
            assert!(msg.contains(want), "expected '{want}' in: {msg}");
            assert!(msg.contains(d.file_name().unwrap().to_str().unwrap()), "names the file: {msg}");
        };
        // One texel byte flipped.
        let d = copy("flipped.mvol");
        let mut t = std::fs::read(d.join("texels.ktx2")).unwrap();
        let n = t.len();
        t[n - 3] ^= 0x40;
        std::fs::write(d.join("texels.ktx2"), &t).unwrap();
        check(&d, "corrupted");
        // The texels cut short.
        let d = copy("short.mvol");
        std::fs::write(d.join("texels.ktx2"), &t[..n - 100]).unwrap();
        check(&d, "texels.ktx2");
        // The manifest cut short, or with a size that does not match.
        let d = copy("manifest.mvol");
        let m = std::fs::read_to_string(d.join("manifest.json")).unwrap();
        std::fs::write(d.join("manifest.json"), &m[..m.len() / 2]).unwrap();
        check(&d, "not a mobivis volume manifest");
        let d = copy("dims.mvol");
        std::fs::write(d.join("manifest.json"), m.replacen("\"bytes\": ", "\"bytes\": 1", 1)).unwrap();
        check(&d, "texels.bytes");
        let d = copy("escape.mvol");
        std::fs::write(d.join("manifest.json"), m.replace("\"texels.ktx2\"", "\"../good.mvol/texels.ktx2\"")).unwrap();
        check(&d, "file name inside the folder");
        // Missing texels; not an asset at all.
        let d = copy("missing.mvol");
        std::fs::remove_file(d.join("texels.ktx2")).unwrap();
        check(&d, "texels.ktx2");
        check(&dir.join("nothing.mvol"), "no such baked volume");
        // A folder that is not an asset is never replaced.
        let other = dir.join("other.mvol");
        std::fs::create_dir_all(&other).unwrap();
        std::fs::write(other.join("keep.txt"), "mine").unwrap();
        assert!(write_mvol(&other, &a, &src).is_err());
        assert!(other.join("keep.txt").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
