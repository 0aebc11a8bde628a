//! The ray caster's shader: `raycast.wgsl` with the volume binding and
//! `sample_tc` of the 3D-texture or the mosaic path prepended, and each
//! [`Variant`]'s choices compiled in as WGSL constants.

use mobivis_data::RaycastSettings;
use mobivis_data::gpu_volume::TexelFormat;

use super::{VolumeLayout, VolumeTexture};

/// The WGSL source of the ray caster (without its volume binding, see [`raycast_wgsl`]).
pub const RAYCAST_WGSL: &str = include_str!("raycast.wgsl");

/// The volume binding and `sample_tc` of the 3D-texture path.
const SAMPLE_3D: &str = "@group(0) @binding(1) var volume: texture_3d<f32>;

// The scale from volume to texture coordinates (padding to whole blocks).
fn tc_scale() -> vec3f {
    return p.tc_scale.xyz;
}

// The texel value at texture coordinates `t` (volume coordinates · tc_scale()).
fn sample_scaled(t: vec3f) -> f32 {
    let s = textureSampleLevel(volume, volume_sampler, t, 0.0);
    if (RGB) {
        return dot(s, p.channels);
    }
    return s.r;
}

fn sample_tc(tc: vec3f) -> f32 {
    return sample_scaled(tc * tc_scale());
}
";

/// The volume binding and `sample_tc` of the mosaic path: bilinear within
/// two neighbouring slices' tiles (clamped half a texel inside, as
/// clamp-to-edge does, the border keeping the footprint in the tile) and a
/// lerp between them. Tiles are `p.mosaic.zw` texels apart (the slice,
/// its border and any padding to whole compression blocks); with
/// `p.mosaic_page.w` = 4, four slices share a tile in its RGBA channels.
const SAMPLE_MOSAIC: &str = "@group(0) @binding(1) var volume: texture_2d_array<f32>;

// The texel of tile `g` at xy in [0, 1]² (bilinear within the tile).
fn tile_texel(xy: vec2f, g: i32) -> vec4f {
    let per = i32(p.mosaic.y);
    let page = g / per;
    let k = g - page * per;
    let row = i32(p.mosaic.x);
    let corner = vec2f(f32(k % row), f32(k / row)) * p.mosaic.zw;
    let dims = vec2f(1.0) / p.texel.xy;
    let t = corner + vec2f(1.0) + clamp(xy * dims, vec2f(0.5), dims - vec2f(0.5));
    return textureSampleLevel(volume, volume_sampler, t / p.mosaic_page.xy, page, 0.0);
}

fn tc_scale() -> vec3f {
    return vec3f(1.0);
}

fn sample_scaled(t: vec3f) -> f32 {
    return sample_tc(t);
}

fn sample_tc(tc: vec3f) -> f32 {
    let depth = p.mosaic_page.z;
    let z = clamp(tc.z * depth - 0.5, 0.0, depth - 1.0);
    let z0 = floor(z);
    let s0 = i32(z0);
    let s1 = min(s0 + 1, i32(depth) - 1);
    if (p.mosaic_page.w > 1.5) {
        // Four slices per tile in RGBA: both slices from one fetch unless
        // s1 starts the next tile (then its channel 0).
        let g0 = s0 / 4;
        let t0 = tile_texel(tc.xy, g0);
        let v0 = t0[s0 - 4 * g0];
        var v1 = v0;
        if (s1 / 4 == g0) {
            v1 = t0[s1 - 4 * g0];
        } else {
            v1 = tile_texel(tc.xy, s1 / 4).x;
        }
        return mix(v0, v1, z - z0);
    }
    if (RGB) {
        return mix(dot(tile_texel(tc.xy, s0), p.channels), dot(tile_texel(tc.xy, s1), p.channels), z - z0);
    }
    return mix(tile_texel(tc.xy, s0).r, tile_texel(tc.xy, s1).r, z - z0);
}
";

/// The ray caster's WGSL for the 3D-texture path or the mosaic path, in
/// composite with shading, skipping, clipping and a backdrop compiled in
/// (what the slice passes append to: they use its functions).
pub fn raycast_wgsl(mosaic: bool) -> String {
    raycast_wgsl_variant(Variant {
        mosaic,
        mode: 0,
        shade: true,
        skip: true,
        clip: true,
        backdrop: true,
        rgb: true,
        gradop: true,
        tf2d: false,
        pieces: None,
        correct: true,
        shadow: false,
    })
}

/// A specialization of the ray caster, its choices compiled in as WGSL
/// constants (`MODE`, `SHADE`, `SKIP`, `CLIP`, `BACKDROP`, `RGB`, `GRADOP`): software
/// rasterizers run a branch's body for every lane even when a uniform says
/// none takes it, so a composite loop carrying unused gradient shading cost
/// 2.5× (measured on llvmpipe). Pipelines are made per variant on first use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Variant {
    /// The mosaic path (else the 3D texture).
    pub mosaic: bool,
    /// The mode ([`mobivis_data::RenderMode::index`]).
    pub mode: u32,
    /// Composite shades with the gradient.
    pub shade: bool,
    /// Rays read the brick occupancy to jump empty bricks.
    pub skip: bool,
    /// A crop box or clip planes.
    pub clip: bool,
    /// Opaque geometry to stop at and composite over.
    pub backdrop: bool,
    /// The texels are RGB blocks (BC1, ETC2) whose channels' mean is the value.
    pub rgb: bool,
    /// Composite multiplies opacity by the transfer function's gradient opacity.
    pub gradop: bool,
    /// Composite reads the 2D transfer function (value × gradient magnitude).
    pub tf2d: bool,
    /// Composite evaluates the transfer function in closed form
    /// ([`mobivis_data::transfer::AnalyticTf`]) instead of reading the table:
    /// its colour and opacity piece counts, unrolled into the shader
    /// (uniform reads at constant offsets; a loop over a uniform array cost
    /// llvmpipe a per-lane gather per piece, slower than the table).
    pub pieces: Option<(u8, u8)>,
    /// The closed form corrects opacity for a step other than one voxel.
    pub correct: bool,
    /// Volume shadows ([`ShadowTexture`]) in composite shading.
    pub shadow: bool,
}

impl Variant {
    /// The variant a frame of `settings` on a volume of `layout` takes.
    pub fn of(vol: &VolumeTexture, settings: &RaycastSettings, skip: bool, backdrop: bool, shadow: bool) -> Self {
        let pieces = settings.analytic(vol.range).map(|a| (a.color.len() as u8, a.opacity.len() as u8));
        Variant {
            mosaic: matches!(vol.layout, VolumeLayout::Mosaic(_)),
            rgb: matches!(vol.texel_format, TexelFormat::Block(c) if c.is_rgb()),
            gradop: settings.mode == mobivis_data::RenderMode::Composite && !settings.tf.gradient_opacity.is_empty(),
            tf2d: settings.mode == mobivis_data::RenderMode::Composite && settings.tf.tf2d.is_some(),
            pieces,
            correct: pieces.is_some() && settings.step_voxels != 1.0,
            shadow: shadow && settings.tf.shade && settings.mode == mobivis_data::RenderMode::Composite,
            mode: settings.mode.index(),
            shade: settings.tf.shade && settings.mode == mobivis_data::RenderMode::Composite,
            skip: skip && matches!(settings.mode, mobivis_data::RenderMode::Composite | mobivis_data::RenderMode::Iso),
            clip: !settings.clip.is_none(),
            backdrop,
        }
    }
}

/// The WGSL of one [`Variant`].
pub fn raycast_wgsl_variant(v: Variant) -> String {
    let sample = if v.mosaic { SAMPLE_MOSAIC } else { SAMPLE_3D };
    // The sampling functions read the uniform, so they follow its declaration.
    let at = RAYCAST_WGSL.find("@group(0) @binding(2)").unwrap_or(0);
    format!(
        "const MODE: u32 = {}u;\nconst SHADE: bool = {};\nconst SKIP: bool = {};\nconst CLIP: bool = {};\n\
         const BACKDROP: bool = {};\nconst RGB: bool = {};\nconst GRADOP: bool = {};\nconst TF2D: bool = {};\n\
         const ANALYTIC: bool = {};\nconst CORRECT: bool = {};\nconst SHADOW: bool = {};\n{}{sample}\n{}",
        v.mode,
        v.shade,
        v.skip,
        v.clip,
        v.backdrop,
        v.rgb,
        v.gradop,
        v.tf2d,
        v.pieces.is_some(),
        v.correct,
        v.shadow,
        &RAYCAST_WGSL[..at],
        &RAYCAST_WGSL[at..]
    ) + &closed_form_wgsl(v.pieces.unwrap_or((0, 0)))
        + if v.shadow { SHADOW_3D } else { NO_SHADOW }
}

/// The shadow grid's binding and read (only in shadowed variants: the
/// minimal tier has no 3D textures).
const SHADOW_3D: &str = "
@group(0) @binding(10) var shadow_tex: texture_3d<f32>;

// The transmittance toward the shadows' light at `pos` (ShadowGrid::sample).
fn shadow_at(pos: vec3f) -> f32 {
    return textureSampleLevel(shadow_tex, volume_sampler, pos * p.inv_extent.xyz + 0.5, 0.0).r;
}
";

const NO_SHADOW: &str = "
fn shadow_at(pos: vec3f) -> f32 {
    return 1.0;
}
";

/// `tf_closed_form(u)`, the CPU twin's `AnalyticTf::eval` unrolled for
/// `(colour, opacity)` pieces (the uniform's `tf_cx`, `tf_cd`, `tf_a`).
fn closed_form_wgsl((nc, na): (u8, u8)) -> String {
    let mut f = String::from(
        "\n// The transfer function in closed form at u (AnalyticTf::eval), unrolled.\n\
         fn tf_closed_form(cf: ClosedForm, u0: f32) -> vec4f {\n    let u = clamp(u0, 0.0, 1.0);\n    \
         var rgb = cf.base.rgb;\n    var a = cf.base.a;\n",
    );
    for i in 0..nc {
        f += &format!("    rgb += clamp((u - cf.cx[{i}].x) * cf.cx[{i}].y, 0.0, 1.0) * cf.cd[{i}].rgb;\n");
    }
    for i in 0..na {
        f += &format!("    a += clamp((u - cf.a[{i}].x) * cf.a[{i}].y, 0.0, 1.0) * cf.a[{i}].z;\n");
    }
    f + "    if (CORRECT) {\n        a = 1.0 - pow(max(1.0 - a, 0.0), cf.step);\n    }\n    \
         return vec4f(rgb, a);\n}\n"
}

#[cfg(test)]
mod tests {
    #[test]
    fn raycast_shader_validates_with_naga() {
        for mosaic in [false, true] {
            for mode in 0..5 {
                for k in 0..512u32 {
                    let (shade, skip, clip, backdrop) = (k & 1 != 0, k & 2 != 0, k & 4 != 0, k & 8 != 0);
                    let (rgb, gradop, tf2d) = (k & 16 != 0, k & 32 != 0, k & 64 != 0);
                    let pieces = (k & 128 != 0).then_some(((k % 8) as u8, (k / 64 % 8) as u8));
                    let correct = k & 256 != 0;
                    let shadow = k % 3 == 0;
                    let v = super::Variant {
                        shadow,
                        mosaic,
                        mode,
                        shade,
                        skip,
                        clip,
                        backdrop,
                        rgb,
                        gradop,
                        tf2d,
                        pieces,
                        correct,
                    };
                    crate::validate_wgsl(&super::raycast_wgsl_variant(v), &format!("{v:?}"));
                }
            }
        }
    }
}
