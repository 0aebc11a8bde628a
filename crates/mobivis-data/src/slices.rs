//! Slice-based volume rendering on the CPU side: the proxy geometry of the
//! two slice renderers (Engel et al., *Real-Time Volume Graphics*, ch. 3)
//! and the plane of a multiplanar reformat (MPR).
//!
//! - **2D axis-aligned stacks**: one rectangle per voxel slice across the
//!   axis the view looks along most ([`dominant_axis`]), at the slices'
//!   centres, drawn back to front ([`axis_stack`]).
//! - **3D view-aligned slices**: planes perpendicular to the view direction,
//!   `step` apart, clipped to the volume box ([`view_aligned`]); they start
//!   half a step inside the box along the view, so an axis view with a step
//!   of one voxel puts them on voxel centres (the exact mode).
//! - **MPR**: [`MprPlane`], a plane of pixels through the volume — an axis
//!   slice at a voxel index, or any oblique plane.
//!
//! Positions are in the volume frame (mm, grid centred at the origin), as
//! in [`crate::raycast`].

use glam::Vec3;

use crate::{Camera, ViewAxis};

/// One slice polygon: a convex fan, vertices in order.
#[derive(Debug, Clone, PartialEq)]
pub struct SlicePolygon {
    /// Vertices of the convex polygon (3 to 6), in order around it.
    pub vertices: Vec<Vec3>,
}

/// The axis (0, 1, 2) along which `forward` points most.
pub fn dominant_axis(forward: Vec3) -> usize {
    let a = forward.abs();
    if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    }
}

/// The slices of the axis-aligned stack across `axis` of a volume of
/// `dims` voxels and `extent` mm, ordered back to front for a view along
/// `forward`: rectangles at the voxel centres along `axis`, as `(slice
/// index, corners)`.
pub fn axis_stack(dims: [u32; 3], extent: Vec3, axis: usize, forward: Vec3) -> Vec<(u32, SlicePolygon)> {
    let half = extent * 0.5;
    let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
    let n = dims[axis];
    let spacing = extent[axis] / n as f32;
    let mut out: Vec<(u32, SlicePolygon)> = (0..n)
        .map(|k| {
            let t = -half[axis] + (k as f32 + 0.5) * spacing;
            let corner = |sb: f32, sc: f32| {
                let mut v = Vec3::ZERO;
                v[axis] = t;
                v[b] = sb * half[b];
                v[c] = sc * half[c];
                v
            };
            (
                k,
                SlicePolygon {
                    vertices: vec![corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)],
                },
            )
        })
        .collect();
    // Back to front: the slices farthest along `forward` first (the
    // highest index when looking towards +axis).
    if forward[axis] >= 0.0 {
        out.reverse();
    }
    out
}

/// Planes perpendicular to `forward` (unit), about `step` mm apart (a whole
/// number of them spans the box), clipped to the box of `extent`, back to
/// front (farthest along `forward` first), at most `max`; and the spacing
/// used.
pub fn view_aligned(extent: Vec3, forward: Vec3, step: f32, max: usize) -> (Vec<SlicePolygon>, f32) {
    let half = extent * 0.5;
    let n = forward.normalize_or(Vec3::Z);
    // The box spans [-r, r] along n.
    let r = half.x * n.x.abs() + half.y * n.y.abs() + half.z * n.z.abs();
    let count = (((2.0 * r) / step).round() as usize).clamp(1, max.max(1));
    let step = 2.0 * r / count as f32;
    let corners: Vec<Vec3> = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            ) * half
        })
        .collect();
    let edges = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)];
    // An orthonormal basis of the plane, for ordering the vertices.
    let u = if n.x.abs() < 0.9 { Vec3::X } else { Vec3::Y };
    let u = (u - n * u.dot(n)).normalize();
    let v = n.cross(u);
    let mut out = Vec::with_capacity(count);
    for k in (0..count).rev() {
        let t = -r + (k as f32 + 0.5) * step;
        let mut pts: Vec<Vec3> = Vec::with_capacity(6);
        for &(a, b) in &edges {
            let (pa, pb) = (corners[a], corners[b]);
            let (da, db) = (pa.dot(n) - t, pb.dot(n) - t);
            if (da <= 0.0) != (db <= 0.0) {
                let s = da / (da - db);
                pts.push(pa + (pb - pa) * s);
            }
        }
        if pts.len() < 3 {
            continue;
        }
        let centre = pts.iter().copied().sum::<Vec3>() / pts.len() as f32;
        pts.sort_by(|p, q| {
            let (dp, dq) = (*p - centre, *q - centre);
            dp.dot(v).atan2(dp.dot(u)).total_cmp(&dq.dot(v).atan2(dq.dot(u)))
        });
        pts.dedup_by(|a, b| a.distance_squared(*b) < 1e-12);
        if pts.len() >= 3 {
            out.push(SlicePolygon { vertices: pts });
        }
    }
    (out, step)
}

impl SlicePolygon {
    /// The triangles of the fan, three vertices each.
    pub fn triangles(&self) -> impl Iterator<Item = [Vec3; 3]> + '_ {
        (1..self.vertices.len().saturating_sub(1)).map(|i| [self.vertices[0], self.vertices[i], self.vertices[i + 1]])
    }
}

/// A plane of pixels through the volume: pixel `(px, py)` (rows top to
/// bottom) samples the volume frame at
/// `origin + (px + ½ − width/2)·right + (height/2 − py − ½)·up`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MprPlane {
    /// The image centre (volume frame, mm).
    pub origin: Vec3,
    /// One pixel to the right (mm).
    pub right: Vec3,
    /// One pixel up (mm).
    pub up: Vec3,
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
}

impl MprPlane {
    /// The voxel slice `index` across the axis `view` looks along, one pixel
    /// per voxel, oriented as the exact mode orients that view (see
    /// [`Camera::exact_view`]): each pixel centre is a voxel centre.
    pub fn axis(view: ViewAxis, dims: [u32; 3], extent: Vec3, index: u32) -> MprPlane {
        let (_, up, right) = view.basis();
        let (ca, ra) = view.image_axes();
        let a = view.axis();
        let spacing = extent / Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        let mut origin = Vec3::ZERO;
        origin[a] = -extent[a] * 0.5 + (index.min(dims[a] - 1) as f32 + 0.5) * spacing[a];
        MprPlane { origin, right: right * spacing[ca], up: up * spacing[ra], width: dims[ca], height: dims[ra] }
    }

    /// An oblique plane through `centre` with unit `normal`, `width ×
    /// height` pixels of `pixel` mm, its up as close to `up_hint` as the
    /// normal allows.
    pub fn oblique(centre: Vec3, normal: Vec3, up_hint: Vec3, pixel: f32, width: u32, height: u32) -> MprPlane {
        let n = normal.normalize_or(Vec3::Z);
        let mut up = up_hint - n * up_hint.dot(n);
        if up.length_squared() < 1e-8 {
            up = if n.x.abs() < 0.9 { Vec3::X } else { Vec3::Y };
            up -= n * up.dot(n);
        }
        let up = up.normalize();
        let right = up.cross(n);
        MprPlane { origin: centre, right: right * pixel, up: up * pixel, width, height }
    }

    /// The volume-frame position of pixel `(px, py)`.
    pub fn position(&self, px: u32, py: u32) -> Vec3 {
        let x = px as f32 + 0.5 - self.width as f32 * 0.5;
        let y = self.height as f32 * 0.5 - py as f32 - 0.5;
        self.origin + self.right * x + self.up * y
    }

    /// The orthographic camera that looks at this plane head on (its image
    /// plane is the MPR plane; `eye` the image centre).
    pub fn camera(&self) -> Camera {
        let (r, u) = (self.right.normalize(), self.up.normalize());
        Camera {
            eye: self.origin,
            forward: u.cross(r),
            up: u,
            right: r,
            projection: crate::Projection::Orthographic {
                width: self.right.length() * self.width as f32,
                height: self.up.length() * self.height as f32,
            },
        }
    }
}

/// An axis-aligned MPR slice of a volume: grey pixels, RGBA8 ([`axis_slice`]).
#[derive(Debug, Clone)]
pub struct Slice {
    /// RGBA8 pixels.
    pub rgba: Vec<u8>,
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// The voxel slice shown.
    pub index: u32,
    /// Slices along the axis.
    pub count: u32,
}

/// The slice `req` of `vol` in the grey window `window`, resampled
/// (bilinear within the slice) so its longest side is `req.size` pixels
/// with square physical pixels. Orientation is the radiological one for
/// data in LPS order: axial (`z`) with the patient's front at the top,
/// coronal (`y`) and sagittal (`x`) with the head at the top.
pub fn axis_slice(vol: &crate::Volume, req: &crate::view::SliceRequest, window: (f32, f32)) -> Slice {
    let dims = vol.dims();
    let sp = vol.spacing();
    let axis = req.axis.min(2);
    // Image columns and rows: voxel axes, and whether rows run down the axis.
    let (ca, ra, flip_rows) = match axis {
        0 => (1, 2, true),
        1 => (0, 2, true),
        _ => (0, 1, false),
    };
    let count = dims[axis];
    let index = ((req.position * count as f32) as u32).min(count - 1);
    let (wmm, hmm) = (dims[ca] as f32 * sp[ca], dims[ra] as f32 * sp[ra]);
    let longest = wmm.max(hmm).max(1e-6);
    let width = ((req.size as f32 * wmm / longest).round() as u32).max(1);
    let height = ((req.size as f32 * hmm / longest).round() as u32).max(1);
    let (lo, hi) = window;
    let inv = 1.0 / (hi - lo).max(1e-12);
    let mut rgba = vec![255u8; (width * height * 4) as usize];
    for py in 0..height {
        let v = (py as f32 + 0.5) / height as f32 * dims[ra] as f32 - 0.5;
        let v = if flip_rows { dims[ra] as f32 - 1.0 - v } else { v };
        for px in 0..width {
            let u = (px as f32 + 0.5) / width as f32 * dims[ca] as f32 - 0.5;
            let at = |cu: i64, cv: i64| {
                let mut p = [0i64; 3];
                p[axis] = index as i64;
                p[ca] = cu;
                p[ra] = cv;
                vol.voxel(p[0], p[1], p[2])
            };
            let (u0, v0) = (u.floor(), v.floor());
            let (fu, fv) = (u - u0, v - v0);
            let (u0, v0) = (u0 as i64, v0 as i64);
            let top = at(u0, v0) * (1.0 - fu) + at(u0 + 1, v0) * fu;
            let bottom = at(u0, v0 + 1) * (1.0 - fu) + at(u0 + 1, v0 + 1) * fu;
            let value = top * (1.0 - fv) + bottom * fv;
            let g = (((value - lo) * inv).clamp(0.0, 1.0) * 255.0).round() as u8;
            let i = ((py * width + px) * 4) as usize;
            rgba[i..i + 3].fill(g);
        }
    }
    Slice { rgba, width, height, index, count }
}

#[cfg(test)]
mod tests {
    use crate::view::SliceRequest;
    use crate::{Volume, VoxelData};

    fn ramp() -> Volume {
        // value = x + 10 y + 100 z on a 4×3×2 grid, spacing 1.
        let mut v = Vec::new();
        for z in 0..2 {
            for y in 0..3 {
                for x in 0..4 {
                    v.push((x + 10 * y + 100 * z) as f32);
                }
            }
        }
        Volume::new([4, 3, 2], Vec3::ONE, VoxelData::F32(v)).unwrap()
    }

    #[test]
    fn an_axial_slice_at_voxel_resolution_shows_the_voxels() {
        let vol = ramp();
        // One pixel per voxel: size = the longest side (4 voxels of x).
        let req = SliceRequest { axis: 2, position: 0.9, window: None, size: 4 };
        let s = axis_slice(&vol, &req, (0.0, 255.0));
        assert_eq!((s.width, s.height, s.index, s.count), (4, 3, 1, 2));
        for y in 0..3 {
            for x in 0..4 {
                let want = (x + 10 * y + 100) as f32;
                let got = s.rgba[((y * 4 + x) * 4) as usize] as f32;
                assert!((got - want).abs() <= 0.5, "({x},{y}): {got} vs {want}");
            }
        }
    }

    #[test]
    fn coronal_slices_put_the_head_at_the_top_and_keep_the_aspect() {
        let vol = ramp();
        let req = SliceRequest { axis: 1, position: 0.0, window: None, size: 8 };
        let s = axis_slice(&vol, &req, (0.0, 255.0));
        // x (4 mm) across, z (2 mm) down: 8×4 pixels.
        assert_eq!((s.width, s.height, s.index), (8, 4, 0));
        let top = s.rgba[0] as f32;
        let bottom = s.rgba[((3 * 8) * 4) as usize] as f32;
        assert!(top > 90.0 && bottom < 10.0, "z = 1 (value ≥ 100) on top: {top}, {bottom}");
    }

    use super::*;

    #[test]
    fn axis_stacks_sit_on_voxel_centres_back_to_front() {
        let s = axis_stack([4, 3, 5], Vec3::new(4.0, 6.0, 10.0), 2, Vec3::new(0.1, 0.0, -1.0));
        assert_eq!(s.len(), 5);
        // Looking down −z: the farthest slice is the lowest z, drawn first.
        assert_eq!(s[0].0, 0);
        assert!((s[0].1.vertices[0].z - (-5.0 + 1.0)).abs() < 1e-6);
        let s = axis_stack([4, 3, 5], Vec3::new(4.0, 6.0, 10.0), 2, Vec3::Z);
        assert_eq!(s[0].0, 4);
        assert_eq!(dominant_axis(Vec3::new(0.2, -0.9, 0.3)), 1);
    }

    #[test]
    fn view_aligned_planes_clip_to_the_box_and_hit_voxel_centres_on_axis_views() {
        let ext = Vec3::new(4.0, 6.0, 10.0);
        // Along −z with a step of one voxel (2 mm): five squares at the voxel centres, far (−z) first.
        let (p, step) = view_aligned(ext, Vec3::NEG_Z, 2.0, 100);
        assert_eq!((p.len(), step), (5, 2.0));
        assert!(p.iter().all(|q| q.vertices.len() == 4));
        let zs: Vec<f32> = p.iter().map(|q| q.vertices[0].z).collect();
        for (k, z) in zs.iter().enumerate() {
            assert!((z - (-4.0 + 2.0 * k as f32)).abs() < 1e-5, "{zs:?}");
        }
        // An oblique direction: every vertex on the box surface, every polygon
        // convex and planar, and the areas sum to the volume / step.
        let n = Vec3::new(0.3, -0.5, 0.8).normalize();
        let step = 0.05;
        let (p, real_step) = view_aligned(ext, n, step, 100_000);
        let mut area = 0.0;
        for q in &p {
            let d0 = q.vertices[0].dot(n);
            for v in &q.vertices {
                assert!((v.dot(n) - d0).abs() < 1e-4);
                let on_face = (0..3).any(|i| (v[i].abs() - ext[i] * 0.5).abs() < 1e-4);
                assert!(on_face, "{v} is not on the box");
            }
            area += q.triangles().map(|[a, b, c]| (b - a).cross(c - a).length() * 0.5).sum::<f32>();
        }
        let volume = area * real_step;
        assert!((volume / 240.0 - 1.0).abs() < 0.01, "swept volume {volume} of 240");
    }

    #[test]
    fn mpr_axis_planes_hit_voxel_centres() {
        let dims = [4, 3, 5];
        let ext = Vec3::new(4.0, 6.0, 10.0);
        let m = MprPlane::axis(ViewAxis::PosZ, dims, ext, 2);
        assert_eq!((m.width, m.height), (4, 3));
        // Pixel (0, 0) is voxel (0, 2, 2) — row 0 is the top, y = dims.y − 1.
        let p = m.position(0, 0);
        assert!((p - Vec3::new(-1.5, 2.0, 0.0)).length() < 1e-5, "{p}");
        let o = MprPlane::oblique(Vec3::ZERO, Vec3::new(0.0, 1.0, 1.0), Vec3::Z, 0.5, 8, 8);
        assert!(o.right.dot(Vec3::new(0.0, 1.0, 1.0)).abs() < 1e-6 && o.up.dot(Vec3::new(0.0, 1.0, 1.0)).abs() < 1e-6);
        assert!((o.right.length() - 0.5).abs() < 1e-6);
    }
}
