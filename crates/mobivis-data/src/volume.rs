//! Scalar volumes as loaded from disk: dimensions, spacing, voxels, world transform.

use glam::{Mat3, Mat4, Vec3};

/// The voxel type a volume keeps in memory. Readers convert the types of a
/// file to the closest of these without losing information where they can:
/// `i8 → i16`, 32/64-bit integers and `f64` → `f32`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum VoxelType {
    /// Unsigned 8-bit.
    U8,
    /// Signed 16-bit (CT in Hounsfield units, most MRI).
    I16,
    /// Unsigned 16-bit.
    U16,
    /// 32-bit float.
    F32,
}

impl VoxelType {
    /// Bytes per voxel.
    pub fn size(self) -> usize {
        match self {
            VoxelType::U8 => 1,
            VoxelType::I16 | VoxelType::U16 => 2,
            VoxelType::F32 => 4,
        }
    }

    /// Significant bits of a voxel (24 for `f32`, its mantissa).
    pub fn significant_bits(self) -> u32 {
        match self {
            VoxelType::U8 => 8,
            VoxelType::I16 | VoxelType::U16 => 16,
            VoxelType::F32 => 24,
        }
    }

    /// Lower-case name (`u8`, `i16`, `u16`, `f32`).
    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::I16 => "i16",
            VoxelType::U16 => "u16",
            VoxelType::F32 => "f32",
        }
    }
}

impl std::fmt::Display for VoxelType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Voxel storage, x fastest, then y, then z.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum VoxelData {
    /// Unsigned 8-bit voxels.
    U8(Vec<u8>),
    /// Signed 16-bit voxels.
    I16(Vec<i16>),
    /// Unsigned 16-bit voxels.
    U16(Vec<u16>),
    /// 32-bit float voxels.
    F32(Vec<f32>),
}

impl VoxelData {
    /// The voxel type.
    pub fn voxel_type(&self) -> VoxelType {
        match self {
            VoxelData::U8(_) => VoxelType::U8,
            VoxelData::I16(_) => VoxelType::I16,
            VoxelData::U16(_) => VoxelType::U16,
            VoxelData::F32(_) => VoxelType::F32,
        }
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        match self {
            VoxelData::U8(v) => v.len(),
            VoxelData::I16(v) => v.len(),
            VoxelData::U16(v) => v.len(),
            VoxelData::F32(v) => v.len(),
        }
    }

    /// True when there are no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Voxel `i` as `f32`.
    #[inline]
    pub fn get(&self, i: usize) -> f32 {
        match self {
            VoxelData::U8(v) => v[i] as f32,
            VoxelData::I16(v) => v[i] as f32,
            VoxelData::U16(v) => v[i] as f32,
            VoxelData::F32(v) => v[i],
        }
    }

    /// Minimum and maximum over all finite voxels (`(0, 0)` when there are none).
    pub fn range(&self) -> (f32, f32) {
        fn mm<T: Copy + PartialOrd + Into<f32>>(v: &[T]) -> (f32, f32) {
            let mut it = v.iter().copied();
            let Some(first) = it.next() else { return (0.0, 0.0) };
            let (mut lo, mut hi) = (first, first);
            for x in it {
                if x < lo {
                    lo = x;
                }
                if x > hi {
                    hi = x;
                }
            }
            (lo.into(), hi.into())
        }
        match self {
            VoxelData::U8(v) => mm(v),
            VoxelData::I16(v) => mm(v),
            VoxelData::U16(v) => mm(v),
            VoxelData::F32(v) => {
                let mut lo = f32::INFINITY;
                let mut hi = f32::NEG_INFINITY;
                for &x in v.iter().filter(|x| x.is_finite()) {
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
                if lo > hi { (0.0, 0.0) } else { (lo, hi) }
            }
        }
    }
}

/// Why a volume could not be built from its parts.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum VolumeError {
    /// A dimension is zero.
    #[error("volume dimensions {0:?} contain a zero")]
    ZeroDimension([u32; 3]),
    /// The voxel count does not match the dimensions.
    #[error("volume dimensions {dims:?} need {expected} voxels, got {got}")]
    WrongVoxelCount {
        /// Dimensions.
        dims: [u32; 3],
        /// Voxels the dimensions need.
        expected: u64,
        /// Voxels given.
        got: u64,
    },
    /// A spacing is not a positive finite number.
    #[error("voxel spacing {0:?} must be positive and finite")]
    BadSpacing([f32; 3]),
}

/// A scalar volume: a regular grid of voxels with a physical spacing and a
/// placement in the patient / world frame.
///
/// Conventions: voxel `(i, j, k)` is `data[i + dims.x * (j + dims.y * k)]`;
/// `world` maps voxel indices (voxel centres at integer indices) to world
/// millimetres in the DICOM patient frame LPS (+x left, +y posterior,
/// +z superior). Readers of RAS formats (NIfTI) convert to LPS. Rendering
/// happens in the voxel frame scaled by `spacing`; `world` orients cameras.
#[derive(Debug, Clone, PartialEq)]
pub struct Volume {
    dims: [u32; 3],
    spacing: Vec3,
    data: VoxelData,
    world: Mat4,
    range: (f32, f32),
}

impl Volume {
    /// Builds a volume; the world transform is the spacing alone (axes
    /// aligned with LPS, origin at voxel 0).
    pub fn new(dims: [u32; 3], spacing: Vec3, data: VoxelData) -> Result<Self, VolumeError> {
        if dims.contains(&0) {
            return Err(VolumeError::ZeroDimension(dims));
        }
        if !(spacing.is_finite() && spacing.min_element() > 0.0) {
            return Err(VolumeError::BadSpacing(spacing.to_array()));
        }
        let expected = dims.iter().map(|&d| d as u64).product::<u64>();
        if expected != data.len() as u64 {
            return Err(VolumeError::WrongVoxelCount { dims, expected, got: data.len() as u64 });
        }
        let range = data.range();
        Ok(Self { dims, spacing, data, world: Mat4::from_scale(spacing), range })
    }

    /// Replaces the world transform (voxel index → LPS millimetres). A
    /// transform that is not invertible or not finite is ignored and the
    /// spacing-only transform is kept; returns whether it was accepted.
    pub fn set_world(&mut self, world: Mat4) -> bool {
        let ok = world.is_finite() && world.as_dmat4().determinant().abs() > 1e-12;
        if ok {
            self.world = world;
        }
        ok
    }

    /// Builder form of [`Volume::set_world`].
    pub fn with_world(mut self, world: Mat4) -> Self {
        self.set_world(world);
        self
    }

    /// Voxels along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Physical size of a voxel along x, y, z (millimetres for medical data).
    pub fn spacing(&self) -> Vec3 {
        self.spacing
    }

    /// The voxels.
    pub fn data(&self) -> &VoxelData {
        &self.data
    }

    /// The voxel type kept in memory.
    pub fn voxel_type(&self) -> VoxelType {
        self.data.voxel_type()
    }

    /// Voxel index → world (LPS millimetres).
    pub fn world(&self) -> Mat4 {
        self.world
    }

    /// Minimum and maximum voxel value.
    pub fn range(&self) -> (f32, f32) {
        self.range
    }

    /// Number of voxels.
    pub fn voxel_count(&self) -> u64 {
        self.dims.iter().map(|&d| d as u64).product()
    }

    /// Bytes of voxel data.
    pub fn byte_size(&self) -> u64 {
        self.voxel_count() * self.voxel_type().size() as u64
    }

    /// Physical extent of the grid (dims × spacing).
    pub fn extent(&self) -> Vec3 {
        Vec3::new(self.dims[0] as f32, self.dims[1] as f32, self.dims[2] as f32) * self.spacing
    }

    /// Whether the values look like a CT in Hounsfield units (air below
    /// −500, bone above 300).
    pub fn looks_like_ct(&self) -> bool {
        let (lo, hi) = self.range;
        lo <= -500.0 && hi >= 300.0
    }

    /// A histogram of the values in `bins` equal bins over [`Self::range`],
    /// from at most about two million voxels (an even stride through the
    /// grid: enough for a transfer-function editor or a threshold).
    pub fn histogram(&self, bins: usize) -> Vec<u64> {
        let bins = bins.max(1);
        let (lo, hi) = self.range;
        let mut hist = vec![0u64; bins];
        let d = &self.data;
        let scale = if hi > lo { bins as f32 / (hi - lo) } else { 0.0 };
        let stride = (d.len() / 2_000_000).max(1);
        for i in (0..d.len()).step_by(stride) {
            let b = ((d.get(i) - lo) * scale).clamp(0.0, (bins - 1) as f32) as usize;
            hist[b] += 1;
        }
        hist
    }

    /// Otsu's threshold over a 256-bin [`Self::histogram`]: the value that
    /// best splits the voxels into two classes (the default iso value of
    /// non-CT data).
    pub fn otsu_threshold(&self) -> f32 {
        let (lo, hi) = self.range;
        if hi <= lo {
            return lo;
        }
        let hist = self.histogram(256);
        let total: u64 = hist.iter().sum();
        let sum_all: f64 = hist.iter().enumerate().map(|(i, &c)| i as f64 * c as f64).sum();
        let (mut w0, mut sum0, mut best, mut best_t) = (0u64, 0f64, -1f64, 0usize);
        for (t, &c) in hist.iter().enumerate() {
            w0 += c;
            if w0 == 0 || w0 == total {
                continue;
            }
            sum0 += t as f64 * c as f64;
            let m0 = sum0 / w0 as f64;
            let m1 = (sum_all - sum0) / (total - w0) as f64;
            let between = w0 as f64 * (total - w0) as f64 * (m0 - m1).powi(2);
            if between > best {
                best = between;
                best_t = t;
            }
        }
        lo + (best_t as f32 + 0.5) / 256.0 * (hi - lo)
    }

    /// Voxel value at integer coordinates, clamped to the grid.
    #[inline]
    pub fn voxel(&self, x: i64, y: i64, z: i64) -> f32 {
        let [dx, dy, dz] = self.dims.map(|d| d as i64);
        let x = x.clamp(0, dx - 1) as usize;
        let y = y.clamp(0, dy - 1) as usize;
        let z = z.clamp(0, dz - 1) as usize;
        self.data.get(x + dx as usize * (y + dy as usize * z))
    }

    /// Directions of the world (LPS) axes expressed in the scaled voxel
    /// frame the renderer uses (voxel axes × spacing), unit length: returns
    /// `(anterior, superior)`. Cameras use them so that default views look
    /// at the patient's face with the head up.
    pub fn anatomical_axes(&self) -> (Vec3, Vec3) {
        // Linear part of the world transform with spacing divided out:
        // columns are the world directions of the voxel axes.
        let m = Mat3::from_mat4(self.world);
        let dirs =
            Mat3::from_cols(m.x_axis.normalize_or_zero(), m.y_axis.normalize_or_zero(), m.z_axis.normalize_or_zero());
        let inv = if dirs.determinant().abs() > 1e-6 { dirs.inverse() } else { Mat3::IDENTITY };
        let anterior = (inv * Vec3::new(0.0, -1.0, 0.0)).normalize_or(Vec3::NEG_Y);
        let mut superior = (inv * Vec3::Z).normalize_or(Vec3::Z);
        // Keep the pair orthogonal (oblique acquisitions).
        superior = (superior - anterior * superior.dot(anterior)).normalize_or(Vec3::Z);
        (anterior, superior)
    }

    /// The volume with its axes reordered: axis `i` of the result is axis
    /// `order[i]` of this one (voxels, dims and spacing permuted; the world
    /// transform follows, so patient positions are kept). `order` must be a
    /// permutation of 0, 1, 2.
    pub fn permute_axes(&self, order: [usize; 3]) -> Volume {
        assert!(order.contains(&0) && order.contains(&1) && order.contains(&2), "{order:?} is not a permutation");
        let d = self.dims.map(|v| v as usize);
        let nd = order.map(|a| self.dims[a]);
        let n = d.iter().product::<usize>();
        let mut idx = Vec::with_capacity(n);
        for k in 0..nd[2] as usize {
            for j in 0..nd[1] as usize {
                for i in 0..nd[0] as usize {
                    let mut o = [0usize; 3];
                    o[order[0]] = i;
                    o[order[1]] = j;
                    o[order[2]] = k;
                    idx.push((o[2] * d[1] + o[1]) * d[0] + o[0]);
                }
            }
        }
        let data = match &self.data {
            VoxelData::U8(v) => VoxelData::U8(idx.iter().map(|&i| v[i]).collect()),
            VoxelData::I16(v) => VoxelData::I16(idx.iter().map(|&i| v[i]).collect()),
            VoxelData::U16(v) => VoxelData::U16(idx.iter().map(|&i| v[i]).collect()),
            VoxelData::F32(v) => VoxelData::F32(idx.iter().map(|&i| v[i]).collect()),
        };
        let spacing = Vec3::new(self.spacing[order[0]], self.spacing[order[1]], self.spacing[order[2]]);
        // New index e_i maps to old index e_order[i]: world' = world · P.
        let mut p = Mat4::ZERO;
        for (i, &a) in order.iter().enumerate() {
            p.col_mut(i)[a] = 1.0;
        }
        p.w_axis = glam::Vec4::W;
        let mut v = Volume::new(nd, spacing, data).expect("permuted dims are non-zero");
        v.set_world(self.world * p);
        v
    }

    /// Downsamples by an integer factor per axis with a box filter (used to
    /// fit texture limits). Factors of 1 keep an axis.
    pub fn downsample(&self, factor: [u32; 3]) -> Volume {
        let f = factor.map(|f| f.max(1));
        let nd = [0, 1, 2].map(|a| self.dims[a].div_ceil(f[a]));
        let n = nd.iter().map(|&d| d as usize).product::<usize>();
        let mut out = Vec::with_capacity(n);
        for z in 0..nd[2] {
            for y in 0..nd[1] {
                for x in 0..nd[0] {
                    let mut sum = 0.0f64;
                    let mut cnt = 0u32;
                    for dz in 0..f[2] {
                        for dy in 0..f[1] {
                            for dx in 0..f[0] {
                                let (sx, sy, sz) = (x * f[0] + dx, y * f[1] + dy, z * f[2] + dz);
                                if sx < self.dims[0] && sy < self.dims[1] && sz < self.dims[2] {
                                    sum += self.voxel(sx as i64, sy as i64, sz as i64) as f64;
                                    cnt += 1;
                                }
                            }
                        }
                    }
                    out.push((sum / cnt.max(1) as f64) as f32);
                }
            }
        }
        let data = match self.data {
            VoxelData::U8(_) => VoxelData::U8(out.iter().map(|v| v.round() as u8).collect()),
            VoxelData::I16(_) => VoxelData::I16(out.iter().map(|v| v.round() as i16).collect()),
            VoxelData::U16(_) => VoxelData::U16(out.iter().map(|v| v.round() as u16).collect()),
            VoxelData::F32(_) => VoxelData::F32(out),
        };
        let spacing = self.spacing * Vec3::new(f[0] as f32, f[1] as f32, f[2] as f32);
        let scale = Mat4::from_scale(Vec3::new(f[0] as f32, f[1] as f32, f[2] as f32));
        // Voxel centre of the new grid sits at the centre of its box.
        let shift = Mat4::from_translation(Vec3::new(
            (f[0] as f32 - 1.0) * 0.5,
            (f[1] as f32 - 1.0) * 0.5,
            (f[2] as f32 - 1.0) * 0.5,
        ));
        let mut v = Volume::new(nd, spacing, data).expect("downsampled dims are non-zero");
        v.set_world(self.world * shift * scale);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permuted_axes_keep_voxels_and_patient_positions() {
        let v = Volume::new([2, 3, 4], Vec3::new(1.0, 2.0, 3.0), VoxelData::U16((0..24).collect())).unwrap();
        let p = v.permute_axes([1, 2, 0]);
        assert_eq!(p.dims(), [3, 4, 2]);
        assert_eq!(p.spacing(), Vec3::new(2.0, 3.0, 1.0));
        for (x, y, z) in [(0, 0, 0), (1, 2, 3), (1, 0, 2)] {
            // p(i, j, k) = v(k, i, j): axis 0 of p is axis 1 of v.
            assert_eq!(p.voxel(y, z, x), v.voxel(x, y, z));
            let wp = p.world().transform_point3(Vec3::new(y as f32, z as f32, x as f32));
            let wv = v.world().transform_point3(Vec3::new(x as f32, y as f32, z as f32));
            assert!((wp - wv).length() < 1e-5);
        }
    }

    #[test]
    fn rejects_bad_shapes() {
        assert!(matches!(Volume::new([0, 1, 1], Vec3::ONE, VoxelData::U8(vec![])), Err(VolumeError::ZeroDimension(_))));
        assert!(matches!(
            Volume::new([2, 2, 2], Vec3::ONE, VoxelData::U8(vec![0; 7])),
            Err(VolumeError::WrongVoxelCount { .. })
        ));
        assert!(matches!(
            Volume::new([1, 1, 1], Vec3::new(1.0, 0.0, 1.0), VoxelData::U8(vec![0])),
            Err(VolumeError::BadSpacing(_))
        ));
    }

    #[test]
    fn range_and_downsample_mean() {
        let data: Vec<i16> = (0..64).map(|i| i as i16 - 10).collect();
        let v = Volume::new([4, 4, 4], Vec3::ONE, VoxelData::I16(data)).unwrap();
        assert_eq!(v.range(), (-10.0, 53.0));
        let d = v.downsample([2, 2, 2]);
        assert_eq!(d.dims(), [2, 2, 2]);
        // First 2x2x2 block: indices 0,1,4,5,16,17,20,21 → mean 10.5 - 10 = 0.5 → rounds to 1 (ties away)
        let expect = [0.0f32, 1., 4., 5., 16., 17., 20., 21.].iter().sum::<f32>() / 8.0 - 10.0;
        assert!((d.voxel(0, 0, 0) - expect.round()).abs() < 1e-6);
        assert_eq!(d.spacing(), Vec3::splat(2.0));
    }

    #[test]
    fn anatomical_axes_identity_is_lps() {
        let v = Volume::new([2, 2, 2], Vec3::ONE, VoxelData::U8(vec![0; 8])).unwrap();
        let (a, s) = v.anatomical_axes();
        assert!((a - Vec3::NEG_Y).length() < 1e-6);
        assert!((s - Vec3::Z).length() < 1e-6);
    }
}
