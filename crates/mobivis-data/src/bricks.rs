//! Empty-space skipping: a min/max grid over bricks of the volume, and the
//! occupancy it gives a transfer function (Krüger & Westermann 2003; the
//! brick grid of Hadwiger et al., *Real-Time Volume Graphics*, ch. 8).
//!
//! Brick `b` covers voxel-space `[b·B, (b+1)·B)` along each axis (voxel
//! centres at `i + ½`). A trilinear sample there reads voxels `b·B − 1 …
//! (b+1)·B`, so the brick's range is taken over those (clamped to the
//! grid): a sample inside a brick never leaves its range. A brick is empty
//! for composite when the transfer function's opacity is 0 over its range
//! (the table entries its values can interpolate between), for the
//! isosurface when its maximum is below the iso value. Skipping empty
//! bricks leaves the image unchanged: the samples the ray keeps are the same
//! lattice `t₀ + (k + j)·step`, and the skipped ones contribute nothing.

use crate::{RaycastSettings, RenderMode, Volume};

/// The default brick side in voxels.
pub const BRICK: u32 = 8;

/// Value ranges per brick.
#[derive(Debug, Clone, PartialEq)]
pub struct BrickGrid {
    /// Brick side in voxels.
    pub brick: u32,
    /// Bricks per axis.
    pub dims: [u32; 3],
    /// Voxels per axis of the volume.
    pub volume_dims: [u32; 3],
    /// Smallest value a sample in each brick can take (x fastest).
    pub min: Vec<f32>,
    /// Largest value.
    pub max: Vec<f32>,
}

impl BrickGrid {
    /// The grid of `vol` with bricks of `brick` voxels.
    pub fn build(vol: &Volume, brick: u32) -> BrickGrid {
        let b = brick.max(1);
        let d = vol.dims();
        let bd = d.map(|v| v.div_ceil(b));
        let n = bd.iter().map(|&v| v as usize).product::<usize>();
        let (mut lo, mut hi) = (vec![f32::INFINITY; n], vec![f32::NEG_INFINITY; n]);
        let span = |k: u32, len: u32| {
            let a = (k * b).saturating_sub(1);
            let e = ((k + 1) * b + 1).min(len);
            (a, e)
        };
        for bz in 0..bd[2] {
            let (z0, z1) = span(bz, d[2]);
            for by in 0..bd[1] {
                let (y0, y1) = span(by, d[1]);
                for bx in 0..bd[0] {
                    let (x0, x1) = span(bx, d[0]);
                    let i = ((bz * bd[1] + by) * bd[0] + bx) as usize;
                    let (mut mn, mut mx) = (f32::INFINITY, f32::NEG_INFINITY);
                    for z in z0..z1 {
                        for y in y0..y1 {
                            for x in x0..x1 {
                                let v = vol.voxel(x as i64, y as i64, z as i64);
                                mn = mn.min(v);
                                mx = mx.max(v);
                            }
                        }
                    }
                    lo[i] = mn;
                    hi[i] = mx;
                }
            }
        }
        BrickGrid { brick: b, dims: bd, volume_dims: d, min: lo, max: hi }
    }

    /// Bricks in the grid.
    pub fn len(&self) -> usize {
        self.min.len()
    }

    /// Whether the grid has no bricks.
    pub fn is_empty(&self) -> bool {
        self.min.is_empty()
    }

    /// Occupancy (1 = rays must sample it) for composite with the lookup
    /// table `lut` spread over `range`; `margin` widens each brick's range
    /// (the texture's quantization: the GPU samples stored texels).
    pub fn occupancy_composite(&self, lut: &[[f32; 4]], range: (f32, f32), margin: f32) -> Vec<u8> {
        let n = lut.len();
        let inv = 1.0 / (range.1 - range.0).max(1e-20);
        // Prefix maximum of "any opacity" over the table, for O(1) queries.
        let mut any = vec![0u32; n + 1];
        for (i, e) in lut.iter().enumerate() {
            any[i + 1] = any[i] + u32::from(e[3] > 0.0);
        }
        let index = |v: f32| ((v - range.0) * inv).clamp(0.0, 1.0) * (n - 1) as f32;
        self.min
            .iter()
            .zip(&self.max)
            .map(|(&lo, &hi)| {
                let a = index(lo - margin).floor() as usize;
                let b = (index(hi + margin).ceil() as usize).min(n - 1);
                u8::from(any[b + 1] > any[a])
            })
            .collect()
    }

    /// Occupancy for the first hit of the isosurface at `iso`.
    pub fn occupancy_iso(&self, iso: f32, margin: f32) -> Vec<u8> {
        self.max.iter().map(|&hi| u8::from(hi + margin >= iso)).collect()
    }

    /// The occupancy of the settings' mode (composite and iso skip; the
    /// projections sample everything), for a volume of value `range`.
    pub fn occupancy(&self, s: &RaycastSettings, range: (f32, f32), margin: f32) -> Option<Vec<u8>> {
        match s.mode {
            RenderMode::Composite => Some(self.occupancy_composite(&s.occupancy_lut(range), range, margin)),
            RenderMode::Iso => Some(self.occupancy_iso(s.iso, margin)),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{VoxelData, synthetic};

    #[test]
    fn brick_ranges_cover_every_trilinear_footprint() {
        let vol = synthetic::shepp_logan(21);
        let g = BrickGrid::build(&vol, 4);
        assert_eq!(g.dims, [6, 6, 6]);
        // Every point's trilinear value lies within the range of its brick.
        let d = vol.dims();
        let mut k = 0u32;
        for i in 0..4000u32 {
            k = k.wrapping_mul(1_103_515_245).wrapping_add(12_345 + i);
            let f = |s: u32, n: u32| (s % 10_000) as f32 / 10_000.0 * n as f32;
            let (x, y, z) = (f(k, d[0]), f(k >> 7, d[1]), f(k >> 14, d[2]));
            let b = [x, y, z].map(|c| (c / 4.0) as usize);
            let bi = (b[2] * 6 + b[1]) * 6 + b[0];
            // Trilinear at voxel-space (x, y, z): voxel centres at i + ½.
            let lerp = |a: f32, c: f32, t: f32| a + (c - a) * t;
            let at = |c: f32| {
                let u = c - 0.5;
                (u.floor() as i64, u - u.floor())
            };
            let ((x0, fx), (y0, fy), (z0, fz)) = (at(x), at(y), at(z));
            let v = |dx: i64, dy: i64, dz: i64| vol.voxel(x0 + dx, y0 + dy, z0 + dz);
            let val = lerp(
                lerp(lerp(v(0, 0, 0), v(1, 0, 0), fx), lerp(v(0, 1, 0), v(1, 1, 0), fx), fy),
                lerp(lerp(v(0, 0, 1), v(1, 0, 1), fx), lerp(v(0, 1, 1), v(1, 1, 1), fx), fy),
                fz,
            );
            assert!(val >= g.min[bi] - 1e-4 && val <= g.max[bi] + 1e-4, "({x}, {y}, {z}): {val} not in brick {b:?}");
        }
    }

    #[test]
    fn occupancy_follows_the_transfer_function() {
        // Two bricks: one all 0, one holding 200.
        let mut v = vec![0u8; 16 * 8 * 8];
        for z in 0..8 {
            for y in 0..8 {
                for x in 8..16 {
                    v[(z * 8 + y) * 16 + x] = 200;
                }
            }
        }
        let vol = Volume::new([16, 8, 8], glam::Vec3::ONE, VoxelData::U8(v)).unwrap();
        let g = BrickGrid::build(&vol, 8);
        assert_eq!((g.min[0], g.max[0], g.min[1], g.max[1]), (0.0, 200.0, 0.0, 200.0), "the overlap reaches across");
        let g4 = BrickGrid::build(&vol, 4);
        // Bricks 0 (x 0..4) reads x ≤ 4: all 0; brick 3 (x 12..16) all 200.
        assert_eq!((g4.max[0], g4.min[3]), (0.0, 200.0));
        // Opacity only above 100 (of 0…255): brick 0 empty, brick 3 occupied.
        let lut: Vec<[f32; 4]> = (0..256).map(|i| [1.0, 1.0, 1.0, if i > 100 { 0.5 } else { 0.0 }]).collect();
        let occ = g4.occupancy_composite(&lut, (0.0, 255.0), 0.0);
        assert_eq!((occ[0], occ[3]), (0, 1));
        // The iso rule: max below the value.
        let iso = g4.occupancy_iso(150.0, 0.0);
        assert_eq!((iso[0], iso[3]), (0, 1));
    }
}
