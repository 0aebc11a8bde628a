//! The static local cubemap of soft shadows (Bala & Lopez Mendez, ARM
//! 2016): the data a bake (`mobivis_bake::local_cubemap`) writes and the
//! run-time lookup both twins implement — this CPU one and the GPU's in
//! `mobivis-render`'s `shade.wgsl`.
//!
//! For a fragment `p` and a spherical light at `L` of radius `R`, the ray
//! `p + t·l` towards the light leaves the box at `H = p + t_H·l` (the box is
//! the proxy of the static geometry); the corrected lookup vector is
//! `H − c` from the capture point `c`, so the texel fetched is the one the
//! bake saw at `H`: a shadow ray from `p`. The visibility is `1 − α`,
//! fetched trilinearly at
//!
//! ```text
//! lod = log2( 2r / (2 · θ_texel · |H − c|) ),  r = t_H · R / |L − p|,  θ_texel = (2 / size) · m²
//! ```
//!
//! — the level whose bilinear footprint (two texels) at `H` spans the
//! light's disc projected from `p` onto the occluder (`m`: the largest
//! component of the unit lookup vector; a texel's angle shrinks towards a
//! face's corners), clamped to the chain. Near the occluder the lookup is
//! sharp, far from it soft.

use glam::Vec3;

use crate::Cubemap;

/// A baked local cubemap: where it was captured, the box it stands for, the
/// colour and the opacity (alpha in every channel) of the static
/// environment, each with a full mip chain.
#[derive(Debug, Clone)]
pub struct LocalCubemap {
    /// The capture point.
    pub position: Vec3,
    /// The box's lower corner.
    pub bbox_min: Vec3,
    /// The box's upper corner.
    pub bbox_max: Vec3,
    /// Colour of the first static surface, black through openings.
    pub colour: Cubemap,
    /// Opacity: 1 a wall, 0 an opening (mean over the texel).
    pub alpha: Cubemap,
}

/// The distance along unit `d` at which a ray from `p` (inside the box, or
/// on it) leaves the box `lo..hi`; `None` when it never does (a zero
/// direction, or `p` outside and moving away).
pub fn box_exit(p: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> Option<f32> {
    let mut t = f32::INFINITY;
    for k in 0..3 {
        if d[k].abs() > 1e-12 {
            let far = ((if d[k] > 0.0 { hi[k] } else { lo[k] }) - p[k]) / d[k];
            t = t.min(far);
        }
    }
    (t.is_finite() && t >= 0.0).then_some(t)
}

/// Where the lookup of fragment `p` towards a light goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lookup {
    /// The corrected lookup vector `H − c` (not normalized).
    pub direction: Vec3,
    /// Distance from the fragment to `H` along the ray to the light.
    pub t_hit: f32,
    /// The mip level of the mip rule (module docs), clamped to the chain.
    pub lod: f32,
}

impl LocalCubemap {
    /// Texels per face side at mip 0.
    pub fn size(&self) -> u32 {
        self.alpha.size()
    }

    /// The corrected lookup of fragment `p` towards a spherical light at
    /// `light` of radius `radius`; `None` when the ray does not leave the
    /// box (the fragment is outside it).
    pub fn lookup(&self, p: Vec3, light: Vec3, radius: f32) -> Option<Lookup> {
        let to_light = light - p;
        let dist = to_light.length();
        if dist <= 0.0 {
            return None;
        }
        let l = to_light / dist;
        let t_hit = box_exit(p, l, self.bbox_min, self.bbox_max)?;
        let direction = p + t_hit * l - self.position;
        let lod = shadow_lod(t_hit, dist, radius, direction, self.size(), self.alpha.mip_count());
        Some(Lookup { direction, t_hit, lod })
    }

    /// The local-corrected reflection (Lopez Mendez 2014) of the static
    /// environment seen from `p` along unit `r`: the ray `p + t·r` leaves
    /// the box at `H`, and the fetch along `H − c` at level `lod` (trilinear)
    /// gives the colour (premultiplied by opacity: what the bake saw at `H`)
    /// and the opacity (0 where the reflection looks out through an opening,
    /// which the far environment then fills). `None` outside the box.
    pub fn reflection(&self, p: Vec3, r: Vec3, lod: f32) -> Option<([f32; 3], f32)> {
        let t = box_exit(p, r, self.bbox_min, self.bbox_max)?;
        let d = p + t * r - self.position;
        Some((sample_trilinear(&self.colour, d, lod), sample_trilinear(&self.alpha, d, lod)[0]))
    }

    /// The level of a reflection off a surface of `roughness` (GGX `α =
    /// roughness²`'s lobe widens with it): `roughness × (mips − 1)`, the
    /// rule the environment's prefiltered chain uses.
    pub fn reflection_lod(&self, roughness: f32) -> f32 {
        roughness.clamp(0.0, 1.0) * self.colour.mip_count().saturating_sub(1) as f32
    }

    /// Visibility of the light from `p` (1 lit, 0 in shadow): one `1 − α`
    /// fetch along the corrected vector at the mip rule's level,
    /// trilinear; 1 outside the box.
    pub fn visibility(&self, p: Vec3, light: Vec3, radius: f32) -> f32 {
        match self.lookup(p, light, radius) {
            Some(k) => 1.0 - sample_trilinear(&self.alpha, k.direction, k.lod)[0],
            None => 1.0,
        }
    }
}

/// The mip rule (module docs): the level whose bilinear footprint (two
/// texels) at the occluder, `|direction|` from the capture point, spans the light's disc
/// projected from a fragment `t_hit` before the occluder and `light_dist`
/// from a light of radius `radius`.
pub fn shadow_lod(t_hit: f32, light_dist: f32, radius: f32, direction: Vec3, size: u32, mips: usize) -> f32 {
    let r = t_hit * radius / light_dist.max(1e-6);
    let d = direction.length().max(1e-6);
    let m = (direction / d).abs().max_element();
    let texel = 2.0 / size.max(1) as f32 * m * m;
    (r / (texel * d)).max(1.0).log2().clamp(0.0, mips.saturating_sub(1) as f32)
}

/// Trilinear lookup of `cube` along `d` at fractional level `lod`.
pub fn sample_trilinear(cube: &Cubemap, d: Vec3, lod: f32) -> [f32; 3] {
    let top = cube.mip_count().saturating_sub(1);
    let lod = lod.clamp(0.0, top as f32);
    let m0 = lod.floor() as usize;
    let f = lod - m0 as f32;
    let a = cube.sample(m0, d);
    if f == 0.0 || m0 == top {
        return a;
    }
    let b = cube.sample(m0 + 1, d);
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * f)
}
