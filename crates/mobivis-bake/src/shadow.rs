//! Volume shadows: the light-transmittance grid of
//! [`mobivis_data::raycast::ShadowGrid`], computed by one sweep of light
//! propagation through the volume — O(grid points), tens of milliseconds
//! for a CT on two cores — instead of a ray toward the light per sample.
//!
//! The grid is swept slice by slice along the axis the light direction is
//! most aligned with, starting from the slice nearest the light (lit: 1).
//! A point of the next slice looks back toward the light to where that ray
//! crosses the previous slice, `q = p + L · t` (`t` the slab's thickness
//! along the ray), reads the previous slice's transmittance and opacity
//! there bilinearly, and is `T(p) = T(q) · (1 − α(q))`, the opacity of the
//! volume at the previous slice's points corrected for the path `t` (the
//! transfer function's opacity per voxel, as composite). Rays leaving the
//! box toward the light come in lit.

use glam::Vec3;
use mobivis_data::raycast::ShadowGrid;
use mobivis_data::transfer::{correct_opacity, lut_lookup};
use mobivis_data::{RaycastSettings, Volume};
use rayon::prelude::*;

use crate::raycast::sample;

/// The grid points per axis for a volume of `dims`: every `factor`-th voxel
/// (at least 2 points per axis).
pub fn grid_dims(dims: [u32; 3], factor: u32) -> [u32; 3] {
    dims.map(|d| d.div_ceil(factor.max(1)).max(2))
}

/// Bakes the transmittance toward `light` (volume frame, toward the light;
/// normalized here) for composite with `s`'s transfer function over the
/// value `range`, on a grid of every `factor`-th voxel. A 2D function
/// shadows with each value's largest opacity over all gradients (the
/// occupancy's table); gradient opacity is not applied to shadows.
pub fn shadow_grid(vol: &Volume, s: &RaycastSettings, range: (f32, f32), light: Vec3, factor: u32) -> ShadowGrid {
    let light = light.try_normalize().unwrap_or(Vec3::Y);
    let dims = grid_dims(vol.dims(), factor);
    let extent = vol.extent();
    let [nx, ny, nz] = dims.map(|d| d as usize);
    // The table's opacity is corrected for the composite step; the per-voxel
    // opacity comes back with the inverse correction, then goes to the path.
    let lut = s.occupancy_lut(range);
    let inv_span = 1.0 / (range.1 - range.0).max(1e-20);
    let per_voxel = |v: f32| {
        let a = lut_lookup(&lut, (v - range.0) * inv_span)[3];
        correct_opacity(a, 1.0 / s.step_voxels.max(1e-6))
    };
    let min_spacing = vol.spacing().min_element();
    let n = [nx, ny, nz];
    let cell = Vec3::new(extent.x / nx as f32, extent.y / ny as f32, extent.z / nz as f32);
    let point = |i: usize, j: usize, k: usize| {
        Vec3::new((i as f32 + 0.5) * cell.x, (j as f32 + 0.5) * cell.y, (k as f32 + 0.5) * cell.z) - extent * 0.5
    };
    // The sweep axis, and the two in-slice axes.
    let a = if light.x.abs() >= light.y.abs() && light.x.abs() >= light.z.abs() {
        0
    } else if light.y.abs() >= light.z.abs() {
        1
    } else {
        2
    };
    let (b, c) = ((a + 1) % 3, (a + 2) % 3);
    // Along the ray toward the light, one slab of the sweep axis.
    let t = cell[a] / light[a].abs();
    let path_voxels = t / min_spacing;
    let (nb, nc) = (n[b], n[c]);
    // Grid indices (x, y, z) of slice ia's in-slice point (ib, ic).
    let ijk = |ia: usize, ib: usize, ic: usize| {
        let mut v = [0usize; 3];
        v[a] = ia;
        v[b] = ib;
        v[c] = ic;
        v
    };
    // Slices from the light's side: `order[0]` is lit.
    let order: Vec<usize> = if light[a] > 0.0 { (0..n[a]).rev().collect() } else { (0..n[a]).collect() };
    let mut trans = vec![0f32; nx * ny * nz];
    // The previous slice's T · (1 − α), in-slice layout (ib fastest).
    let mut prev = vec![0f32; nb * nc];
    // Where a point looks back to in the previous slice, in its grid units.
    let shift_b = light[b] * t / cell[b];
    let shift_c = light[c] * t / cell[c];
    for (step, &ia) in order.iter().enumerate() {
        // Each point's transmittance, and what it passes on to the next slice.
        let (slice, passed): (Vec<f32>, Vec<f32>) = (0..nb * nc)
            .into_par_iter()
            .map(|q| {
                let (ib, ic) = (q % nb, q / nb);
                let t =
                    if step == 0 { 1.0 } else { bilinear_lit(&prev, nb, nc, ib as f32 + shift_b, ic as f32 + shift_c) };
                let [x, y, z] = ijk(ia, ib, ic);
                let v = sample(vol, point(x, y, z) / extent + 0.5);
                (t, t * (1.0 - correct_opacity(per_voxel(v), path_voxels)))
            })
            .unzip();
        for (q, &tq) in slice.iter().enumerate() {
            let [x, y, z] = ijk(ia, q % nb, q / nb);
            trans[(z * ny + y) * nx + x] = tq;
        }
        prev = passed;
    }
    ShadowGrid {
        dims,
        light,
        transmittance: trans.iter().map(|&t| (t.clamp(0.0, 1.0) * 255.0).round() as u8).collect(),
    }
}

/// Bilinear read of a `nb × nc` slice at fractional grid coordinates;
/// outside the slice the ray comes from outside the box: lit (1).
fn bilinear_lit(slice: &[f32], nb: usize, nc: usize, fb: f32, fc: f32) -> f32 {
    let at = |b: i64, c: i64| {
        if b < 0 || c < 0 || b >= nb as i64 || c >= nc as i64 { 1.0 } else { slice[c as usize * nb + b as usize] }
    };
    let (b0, c0) = (fb.floor(), fc.floor());
    let (tb, tc) = (fb - b0, fc - c0);
    let (b0, c0) = (b0 as i64, c0 as i64);
    let lo = at(b0, c0) + (at(b0 + 1, c0) - at(b0, c0)) * tb;
    let hi = at(b0, c0 + 1) + (at(b0 + 1, c0 + 1) - at(b0, c0 + 1)) * tb;
    lo + (hi - lo) * tc
}

#[cfg(test)]
mod tests {
    use super::*;
    use mobivis_data::{Camera, RenderMode, TransferFunction, VoxelData, synthetic};

    fn settings(tf: TransferFunction) -> RaycastSettings {
        RaycastSettings {
            mode: RenderMode::Composite,
            camera: Camera::axis_view(mobivis_data::ViewAxis::PosZ, Vec3::ONE, true, 1.0),
            width: 8,
            height: 8,
            step: 0.5,
            step_voxels: 0.5,
            jitter: false,
            window: (0.0, 1.0),
            iso: 0.5,
            iso_color: [1.0; 3],
            tf,
            lighting: Default::default(),
            clip: Default::default(),
            sampling: Default::default(),
        }
    }

    #[test]
    fn a_uniform_slab_attenuates_as_beer_lambert() {
        // Constant opacity a per voxel everywhere, light straight down -z
        // side (toward +z): the k-th slice from the top has passed k slices
        // of one voxel each, T = (1 − a)^k.
        let n = 16u32;
        let vol = Volume::new([n; 3], Vec3::ONE, VoxelData::U8(vec![100; (n * n * n) as usize])).unwrap();
        let a = 0.1f32;
        let tf = TransferFunction::from_json(&format!(
            r#"{{"name":"c","color":[[0,1,1,1]],"opacity":[[0,{a}],[255,{a}]]}}"#
        ))
        .unwrap();
        let g = shadow_grid(&vol, &settings(tf), (0.0, 255.0), Vec3::Z, 1);
        assert_eq!(g.dims, [n; 3]);
        for k in 0..n as usize {
            let want = (1.0 - a).powi((n as usize - 1 - k) as i32);
            for q in [0usize, 37, 255] {
                let got = g.transmittance[k * 256 + q] as f32 / 255.0;
                assert!((got - want).abs() <= 1.0 / 255.0, "slice {k}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn a_ball_casts_a_shadow_along_the_light_and_nowhere_else() {
        // An opaque ball in empty space lit along a diagonal: the points
        // behind it (away from the light) are dark, the points beside it and
        // in front of it lit — checked against a ray marched toward the light.
        let vol = synthetic::sphere(32, 0.25, 255, 0);
        let tf = TransferFunction::from_json(r#"{"name":"b","color":[[0,1,1,1]],"opacity":[[0,0],[128,0],[200,1]]}"#)
            .unwrap();
        let light = Vec3::new(1.0, 1.0, 0.3).normalize();
        let g = shadow_grid(&vol, &settings(tf), (0.0, 255.0), light, 1);
        let ext = vol.extent();
        let behind = -light * 0.35 * ext.x;
        let front = light * 0.35 * ext.x;
        let beside = light.cross(Vec3::Z).normalize() * 0.4 * ext.x;
        assert!(g.sample(behind, ext) < 0.1, "behind the ball: {}", g.sample(behind, ext));
        assert!(g.sample(front, ext) > 0.95, "between the ball and the light: {}", g.sample(front, ext));
        assert!(g.sample(beside, ext) > 0.95, "beside the ball: {}", g.sample(beside, ext));
        // Against a direct march toward the light (step a tenth of a voxel)
        // at points around the ball: the sweep's diffusion blurs edges, so
        // most points agree within 0.1 and none is off by more than 0.5.
        let mut close = 0;
        let mut total = 0;
        for i in 0..200 {
            let f = |k: u32| ((i * k) % 97) as f32 / 97.0 - 0.5;
            let p = Vec3::new(f(13), f(29), f(53)) * ext * 0.9;
            let mut tr = 1.0f32;
            let mut q = p;
            while q.abs().cmplt(ext * 0.5).all() {
                let v = sample(&vol, q / ext + 0.5);
                let a = if v <= 128.0 { 0.0 } else { ((v - 128.0) / 72.0).min(1.0) };
                tr *= 1.0 - correct_opacity(a, 0.1);
                q += light * 0.1;
            }
            let got = g.sample(p, ext);
            assert!((got - tr).abs() < 0.5, "at {p}: sweep {got} vs march {tr}");
            close += usize::from((got - tr).abs() < 0.1);
            total += 1;
        }
        assert!(close * 10 >= total * 8, "only {close} of {total} points within 0.1 of the march");
    }
}
