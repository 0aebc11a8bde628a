//! AR compositing on the CPU side: placing a model in the photograph's
//! camera frame and the differential-rendering composite.
//!
//! The photograph's camera sits at the origin looking down −Z, +Y up; the
//! real ground is the plane `y = ground.height` under the object. The
//! composite is, per pixel, `c · object + (1 − c) · photo · k`: `c` the
//! object's coverage (2 × 2 rays against its BVH), `object` the rendered
//! shading of the virtual object, and `k` the ground's factor where the
//! pixel's ray meets the ground plane — irradiance with the object over
//! irradiance without ([`crate::ao_bake::ground_shadow`]: its AO and its
//! shadows), 1 elsewhere. Blending happens in linear light.

use glam::{Mat4, Vec3, Vec4};
use mobivis_data::capture::Response;
use mobivis_data::mesh::Scene;
use rayon::prelude::*;

use crate::ao_bake::GroundAo;
use crate::bvh::Bvh;

/// Scales the scene so its largest side is `size` and moves the centre of
/// its footprint (bottom face of the bounds) to `base`.
pub fn place_scene(scene: &mut Scene, base: Vec3, size: f32) {
    let b = scene.bounds();
    let ext = b.size();
    let s = size / ext.x.max(ext.y).max(ext.z).max(1e-9);
    let foot = Vec3::new(0.5 * (b.min.x + b.max.x), b.min.y, 0.5 * (b.min.z + b.max.z));
    for m in &mut scene.meshes {
        for p in &mut m.positions {
            *p = (*p - foot) * s + base;
        }
    }
}

/// The composite (module docs) of `rendered` (RGBA8 sRGB, drawn with
/// `inv_view_proj`'s camera, background black) over `photo` (RGBA8 sRGB,
/// same size), rows top to bottom.
pub fn composite(
    photo: &[u8],
    rendered: &[u8],
    w: u32,
    h: u32,
    inv_view_proj: Mat4,
    bvh: &Bvh,
    ground: &GroundAo,
) -> Vec<u8> {
    // The photograph's camera is at the origin (the module's convention).
    let eye = Vec3::ZERO;
    let ray = |x: f32, y: f32| {
        let far = inv_view_proj * Vec4::new(x / w as f32 * 2.0 - 1.0, 1.0 - y / h as f32 * 2.0, 1.0, 1.0);
        (far.truncate() / far.w - eye).normalize()
    };
    let lin = |c: u8| Response::Srgb.decode(c as f32 / 255.0);
    let enc = |v: f32| (Response::Srgb.encode(v) * 255.0).round() as u8;
    (0..w * h)
        .into_par_iter()
        .flat_map_iter(|p| {
            let (x, y) = ((p % w) as f32, (p / w) as f32);
            let mut cover = 0.0f32;
            for (dx, dy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                if bvh.nearest(eye, ray(x + dx, y + dy), f32::INFINITY).is_some() {
                    cover += 0.25;
                }
            }
            let i = 4 * p as usize;
            let d = ray(x + 0.5, y + 0.5);
            let dy = ground.height - eye.y;
            let factor = if d.y * dy > 1e-9 {
                let g = eye + d * (dy / d.y);
                ground.sample(g.x, g.z)
            } else {
                1.0
            };
            let out: [u8; 4] = std::array::from_fn(|k| {
                if k == 3 {
                    return 255;
                }
                enc(cover * lin(rendered[i + k]) + (1.0 - cover) * lin(photo[i + k]) * factor)
            });
            out
        })
        .collect()
}
