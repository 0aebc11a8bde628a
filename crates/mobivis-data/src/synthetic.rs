//! Built-in datasets generated in code, so demos and tests need no files.

use crate::{Volume, VoxelData};
use glam::Vec3;

/// One ellipsoid of the 3D Shepp–Logan phantom: additive intensity, semi-axes,
/// centre, rotation about z (degrees), all in the phantom's `[-1, 1]³` frame.
struct Ellipsoid {
    value: f32,
    axes: [f32; 3],
    centre: [f32; 3],
    phi_deg: f32,
}

/// VTK's wavelet (`vtkRTAnalyticSource` with its default parameters), the
/// field of VTK's own GPU ray-cast benchmark: `n³` `f32` voxels of unit
/// spacing over the extent `−(n/2 − 1) … n/2` per axis (for 256:
/// `−127 … 128`, as `TestGPURayCastMapperBenchmark`), value
/// `255·exp(−(x² + y² + z²) / (2·0.5²)) + 10 sin(60x) + 18 sin(30y) + 5 cos(40z)`
/// with `x = −i / (n − 1)` for extent index `i` (VTK's centre 0 and scale
/// `1 / (extent max − extent min)`), computed in `f64` as VTK does.
pub fn wavelet(n: u32) -> Volume {
    let n = n.max(2);
    let lo = -(n as i64 / 2 - 1);
    let scale = 1.0 / (n - 1) as f64;
    let coord = |i: u32| -((lo + i as i64) as f64) * scale;
    let mut v = Vec::with_capacity((n as usize).pow(3));
    for k in 0..n {
        let z = coord(k);
        let zf = (5.0 * (40.0 * z).cos()) as f32 as f64;
        for j in 0..n {
            let y = coord(j);
            let yf = (18.0 * (30.0 * y).sin()) as f32 as f64;
            for i in 0..n {
                let x = coord(i);
                let sum = x * x + y * y + z * z;
                let xf = (10.0 * (60.0 * x).sin()) as f32 as f64;
                v.push((255.0 * (-sum * 2.0).exp() + xf + yf + zf) as f32);
            }
        }
    }
    Volume::new([n; 3], Vec3::ONE, VoxelData::F32(v)).expect("a valid wavelet volume")
}

/// The "modified" 3D Shepp–Logan head phantom (Toft's higher-contrast
/// intensities on the ellipsoids of Kak & Slaney's 3D extension, as in
/// Schabel's `phantom3d`), as `i16` voxels in tenths (0…1000), so it exercises
/// the 16-bit path. Rotations other than about z are omitted; the two tilted
/// ellipsoids of the original are rotated about z only.
pub fn shepp_logan(n: u32) -> Volume {
    const E: [Ellipsoid; 10] = [
        Ellipsoid { value: 1.0, axes: [0.69, 0.92, 0.81], centre: [0.0, 0.0, 0.0], phi_deg: 0.0 },
        Ellipsoid { value: -0.8, axes: [0.6624, 0.874, 0.78], centre: [0.0, -0.0184, 0.0], phi_deg: 0.0 },
        Ellipsoid { value: -0.2, axes: [0.11, 0.31, 0.22], centre: [0.22, 0.0, 0.0], phi_deg: -18.0 },
        Ellipsoid { value: -0.2, axes: [0.16, 0.41, 0.28], centre: [-0.22, 0.0, 0.0], phi_deg: 18.0 },
        Ellipsoid { value: 0.1, axes: [0.21, 0.25, 0.41], centre: [0.0, 0.35, -0.15], phi_deg: 0.0 },
        Ellipsoid { value: 0.1, axes: [0.046, 0.046, 0.05], centre: [0.0, 0.1, 0.25], phi_deg: 0.0 },
        Ellipsoid { value: 0.1, axes: [0.046, 0.046, 0.05], centre: [0.0, -0.1, 0.25], phi_deg: 0.0 },
        Ellipsoid { value: 0.1, axes: [0.046, 0.023, 0.05], centre: [-0.08, -0.605, 0.0], phi_deg: 0.0 },
        Ellipsoid { value: 0.1, axes: [0.023, 0.023, 0.02], centre: [0.0, -0.606, 0.0], phi_deg: 0.0 },
        Ellipsoid { value: 0.1, axes: [0.023, 0.046, 0.02], centre: [0.06, -0.605, 0.0], phi_deg: 0.0 },
    ];
    let n = n.max(2);
    let mut data = Vec::with_capacity((n as usize).pow(3));
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [i, j, k].map(|c| (c as f32 + 0.5) / n as f32 * 2.0 - 1.0);
                let mut v = 0.0f32;
                for e in &E {
                    let (s, c) = e.phi_deg.to_radians().sin_cos();
                    let d = [p[0] - e.centre[0], p[1] - e.centre[1], p[2] - e.centre[2]];
                    let x = c * d[0] + s * d[1];
                    let y = -s * d[0] + c * d[1];
                    let z = d[2];
                    let q = (x / e.axes[0]).powi(2) + (y / e.axes[1]).powi(2) + (z / e.axes[2]).powi(2);
                    if q <= 1.0 {
                        v += e.value;
                    }
                }
                data.push((v.max(0.0) * 1000.0).round() as i16);
            }
        }
    }
    let spacing = Vec3::splat(2.0 / n as f32);
    Volume::new([n; 3], spacing, VoxelData::I16(data)).expect("phantom dims are valid")
}

/// The Marschner–Lobb test signal (Marschner & Lobb 1994) on `[-1, 1]³`,
/// `f_M = 6`, `α = 0.25`, values in 0…1 as `f32` voxels. Its 0.5 isosurface
/// is the classic test of reconstruction filters.
pub fn marschner_lobb(n: u32) -> Volume {
    let n = n.max(2);
    let mut data = Vec::with_capacity((n as usize).pow(3));
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let [x, y, z] = [i, j, k].map(|c| (c as f32 + 0.5) / n as f32 * 2.0 - 1.0);
                data.push(marschner_lobb_at(x, y, z));
            }
        }
    }
    let spacing = Vec3::splat(2.0 / n as f32);
    Volume::new([n; 3], spacing, VoxelData::F32(data)).expect("signal dims are valid")
}

/// The Marschner–Lobb function at a point of `[-1, 1]³`.
pub fn marschner_lobb_at(x: f32, y: f32, z: f32) -> f32 {
    use std::f32::consts::PI;
    let (fm, alpha) = (6.0f32, 0.25f32);
    let r = (x * x + y * y).sqrt();
    let rho_r = (2.0 * PI * fm * (PI * r / 2.0).cos()).cos();
    (1.0 - (PI * z / 2.0).sin() + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))
}

/// A ball of value `inside` in a background of `outside` (u8), for tests.
pub fn sphere(n: u32, radius: f32, inside: u8, outside: u8) -> Volume {
    let n = n.max(2);
    let mut data = Vec::with_capacity((n as usize).pow(3));
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = Vec3::new(i as f32, j as f32, k as f32) + 0.5 - n as f32 * 0.5;
                data.push(if p.length() <= radius * n as f32 * 0.5 { inside } else { outside });
            }
        }
    }
    Volume::new([n; 3], Vec3::ONE, VoxelData::U8(data)).expect("sphere dims are valid")
}

/// A `w × h` equirectangular map of `background(direction)` (grey, tinted
/// warm) with blocks of `k × k` pixels set to `value` from the pixel of each
/// direction `d` (right and down): `(d, k, value)`.
pub fn panorama_with_spots(
    w: u32,
    h: u32,
    spots: &[(Vec3, u32, f32)],
    background: impl Fn(Vec3) -> f32,
) -> crate::HdrImage {
    let mut px: Vec<[f32; 3]> = (0..w * h)
        .map(|i| {
            let d =
                crate::env::equirect_direction(((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32);
            let b = background(d);
            [b, 0.9 * b, 0.8 * b]
        })
        .collect();
    for &(d, k, v) in spots {
        let (u, t) = crate::env::equirect_uv(d.normalize());
        let (cx, cy) = ((u * w as f32) as i64, (t * h as f32) as i64);
        for dy in 0..k as i64 {
            for dx in 0..k as i64 {
                let x = (cx + dx).rem_euclid(w as i64) as u32;
                let y = (cy + dy).clamp(0, h as i64 - 1) as u32;
                px[(y * w + x) as usize] = [v, 0.95 * v, 0.85 * v];
            }
        }
    }
    crate::HdrImage::new(w, h, px).expect("sizes are consistent")
}

/// A 512×256 sky (0.2 at the horizon to 1 at the zenith) with three suns of
/// 1, 2×2 and 4×4 pixels at 10⁵, 3·10⁴ and 10⁴ — near the horizon, high,
/// and towards a cube corner (where texels are smallest): the case where a
/// bake that depends on its sizes gains or loses light.
pub fn suns_panorama() -> crate::HdrImage {
    panorama_with_spots(
        512,
        256,
        &[
            (Vec3::new(0.31, 0.12, -0.94), 1, 1e5),
            (Vec3::new(-0.55, 0.6, 0.58), 2, 3e4),
            (Vec3::new(0.577, -0.577, 0.577), 4, 1e4),
        ],
        |d| 0.2 + 0.8 * d.y.max(0.0),
    )
}

/// A 512×256 interior (0.3…0.7) lit by eight small lamps of 1–3 pixels at
/// 450, about 900× the median.
pub fn lamps_panorama() -> crate::HdrImage {
    let lamps: Vec<(Vec3, u32, f32)> = (0..8)
        .map(|i| {
            let a = i as f32 * 0.785 + 0.3;
            (Vec3::new(a.cos(), 0.45 + 0.05 * (i % 3) as f32, a.sin()), 1 + i % 3, 450.0)
        })
        .collect();
    panorama_with_spots(512, 256, &lamps, |d| 0.5 + 0.2 * (3.0 * d.x).sin() * (2.0 * d.z).cos())
}

/// A procedural outdoor sky as an equirectangular HDR map (2:1, `width`
/// wide, conventions of [`crate::env`]): a blue sky brightening towards the
/// horizon, a dim brown ground, and a sun of radiance 2 000 with a 1.5°
/// radius at 35° elevation towards azimuth −Z+X. Deterministic, so demos
/// and tests need no files.
pub fn sky(width: u32) -> crate::HdrImage {
    let width = width.max(4) & !1;
    let height = width / 2;
    let sun = Vec3::new(0.5, 35f32.to_radians().sin(), -0.8).normalize();
    let sun_cos = 1.5f32.to_radians().cos();
    let mut px = Vec::with_capacity((width * height) as usize);
    for y in 0..height {
        for x in 0..width {
            let d = crate::env::equirect_direction((x as f32 + 0.5) / width as f32, (y as f32 + 0.5) / height as f32);
            let rgb = if d.dot(sun) >= sun_cos {
                [2000.0, 1900.0, 1700.0]
            } else if d.y >= 0.0 {
                let t = 1.0 - d.y;
                let glow = d.dot(sun).max(0.0).powi(8) * 2.0;
                [0.25 + 0.7 * t * t + glow, 0.45 + 0.6 * t * t + glow * 0.9, 1.0 + 0.3 * t + glow * 0.7]
            } else {
                let t = (-d.y).min(1.0);
                [0.32 - 0.1 * t, 0.26 - 0.08 * t, 0.2 - 0.06 * t]
            };
            px.push(rgb);
        }
    }
    crate::HdrImage::new(width, height, px).expect("sky size is valid")
}

/// The floor of [`room_panorama`]'s room, below its capture point (metres).
pub const ROOM_FLOOR_Y: f32 = -1.2;

/// A procedural room as seen from its middle, as an equirectangular HDR map
/// (2:1, `width` wide): a 5 × 2.8 × 6 m box with the viewpoint 1.2 m above a
/// checkered floor, walls of coloured tiles and a ceiling of panels
/// (corners for a capture's feature matcher), a window onto a bright sky in
/// the −Z wall and a lamp panel in the ceiling, about 11 stops from the darkest tile to the lamp.
/// Deterministic, for the AR demo: a scene to "scan" with no files.
pub fn room_panorama(width: u32) -> crate::HdrImage {
    let width = width.max(4) & !1;
    let height = width / 2;
    let (lo, hi) = (Vec3::new(-2.5, ROOM_FLOOR_Y, -3.0), Vec3::new(2.5, ROOM_FLOOR_Y + 2.8, 3.0));
    let hash = |x: i32, y: i32, z: i32| {
        let mut v = (x as u32).wrapping_mul(0x8DA6_B343)
            ^ (y as u32).wrapping_mul(0xD816_3841)
            ^ (z as u32).wrapping_mul(0xCB1A_B31F);
        v ^= v >> 13;
        v = v.wrapping_mul(0x5BD1_E995);
        v ^= v >> 15;
        (v & 0xFFFF) as f32 / 65535.0
    };
    let radiance = |d: Vec3| -> [f32; 3] {
        // The nearest wall the ray from the viewpoint (the origin) meets.
        let t = |lo: f32, hi: f32, c: f32| {
            if c > 1e-6 {
                hi / c
            } else if c < -1e-6 {
                lo / c
            } else {
                f32::INFINITY
            }
        };
        let (tx, ty, tz) = (t(lo.x, hi.x, d.x), t(lo.y, hi.y, d.y), t(lo.z, hi.z, d.z));
        let p = d * tx.min(ty).min(tz);
        // Light falls off away from the window and the lamp.
        let lit = 0.35 + 0.25 * (-(p.z - lo.z) / 3.0).exp() + 0.15 * (p.y - lo.y) / (hi.y - lo.y);
        if ty <= tx && ty <= tz {
            if d.y > 0.0 {
                // Ceiling: a 1.2 × 0.8 m lamp panel.
                if p.x.abs() < 0.6 && (p.z + 0.5).abs() < 0.4 {
                    return [60.0, 57.0, 50.0];
                }
                // Acoustic panels of 0.4 m, each its own shade, in a dark grid.
                let (i, k) = ((p.x / 0.4).floor() as i32, (p.z / 0.4).floor() as i32);
                let (fx, fz) = (p.x / 0.4 - i as f32, p.z / 0.4 - k as f32);
                if fx.min(fz) < 0.04 {
                    return [0.06 * lit; 3];
                }
                let shade = 0.3 + 0.5 * hash(i, k, 21);
                return [shade * lit, shade * lit, 0.95 * shade * lit];
            }
            // Floor: 0.5 m checker of oak and slate, each tile its own shade.
            let (i, k) = ((p.x / 0.5).floor() as i32, (p.z / 0.5).floor() as i32);
            let (a, b) = ([0.55, 0.36, 0.2], [0.16, 0.17, 0.2]);
            let tone = if (i + k).rem_euclid(2) == 0 { a } else { b };
            let shade = 0.6 + 0.8 * hash(i, k, 31);
            return tone.map(|v| v * lit * shade);
        }
        let (along, up, wall) = if tz <= tx {
            (p.x, p.y, if d.z < 0.0 { 0 } else { 1 })
        } else {
            (p.z, p.y, if d.x < 0.0 { 2 } else { 3 })
        };
        // Window in the −Z wall: 2.0 × 1.2 m, cross mullions 6 cm wide.
        if wall == 0 && along.abs() < 1.0 && (up - 0.6).abs() < 0.6 {
            if along.abs() < 0.03 || (up - 0.6).abs() < 0.03 {
                return [0.05, 0.045, 0.04];
            }
            let s = 1.0 - (up - 0.6 + 0.6) / 1.2;
            return [6.0 + 4.0 * s, 8.0 + 3.0 * s, 12.0];
        }
        // Tiles of 0.25 m, each its own colour and shade.
        let (i, j) = ((along / 0.25).floor() as i32, (up / 0.25).floor() as i32);
        let (r, g, b) = (hash(i, j, wall), hash(i, j, wall + 7), hash(i, j, wall + 13));
        let shade = 0.15 + 0.85 * r;
        [shade * (0.4 + 0.6 * g) * lit, shade * (0.5 + 0.5 * b) * lit, shade * (0.35 + 0.65 * (1.0 - g)) * lit]
    };
    // 3 × 3 taps per pixel: the tile edges are sharp.
    let mut px = Vec::with_capacity((width * height) as usize);
    for y in 0..height {
        for x in 0..width {
            let mut acc = [0.0f32; 3];
            for j in 0..3 {
                for i in 0..3 {
                    let (u, v) = (
                        (x as f32 + (i as f32 + 0.5) / 3.0) / width as f32,
                        (y as f32 + (j as f32 + 0.5) / 3.0) / height as f32,
                    );
                    let c = radiance(crate::env::equirect_direction(u, v));
                    for k in 0..3 {
                        acc[k] += c[k] / 9.0;
                    }
                }
            }
            px.push(acc);
        }
    }
    crate::HdrImage::new(width, height, px).expect("room size is valid")
}

/// A UV sphere of `radius` at `center` with `rings × 2·rings` quads:
/// positions, exact normals, equirect UVs (UV0 and, for a lightmap, UV1),
/// counter-clockwise outside.
pub fn uv_sphere(center: Vec3, radius: f32, rings: u32) -> crate::mesh::Mesh {
    let rings = rings.max(2);
    let segs = 2 * rings;
    let (mut positions, mut normals, mut uvs) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=segs {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segs as f32;
            let n = Vec3::new(theta.sin() * phi.sin(), theta.cos(), theta.sin() * phi.cos());
            positions.push(center + n * radius);
            normals.push(n);
            uvs.push(glam::Vec2::new(s as f32 / segs as f32, r as f32 / rings as f32));
        }
    }
    let mut indices = Vec::new();
    let row = segs + 1;
    for r in 0..rings {
        for s in 0..segs {
            let (a, b, c, d) = (r * row + s, r * row + s + 1, (r + 1) * row + s, (r + 1) * row + s + 1);
            if r > 0 {
                indices.extend([a, c, b]);
            }
            if r + 1 < rings {
                indices.extend([b, c, d]);
            }
        }
    }
    let mut m = crate::mesh::Mesh::new("sphere", positions, indices);
    m.normals = normals;
    m.uv1 = Some(uvs.clone());
    m.uv0 = Some(uvs);
    m
}

/// The built-in lit model of the demo and the tests: a row of spheres over
/// perceptual roughness 0.1…0.9 (dielectric red in front, gold metal
/// behind) on a grey ground plane, with one emissive sphere. Every mesh has
/// UV1 for a lightmap of its own.
pub fn material_spheres() -> crate::mesh::Scene {
    use crate::mesh::{Material, Mesh, Scene};
    use glam::Vec4;
    let mut meshes = Vec::new();
    let mut materials = Vec::new();
    for row in 0..2 {
        for i in 0..5 {
            let roughness = 0.1 + 0.2 * i as f32;
            let (metallic, base) =
                if row == 0 { (0.0, Vec4::new(0.8, 0.1, 0.08, 1.0)) } else { (1.0, Vec4::new(1.0, 0.78, 0.34, 1.0)) };
            materials.push(Material {
                name: format!("r{roughness:.1} m{metallic}"),
                base_color: base,
                metallic,
                roughness,
                ..Material::default()
            });
            let mut s = uv_sphere(Vec3::new(-2.2 + 1.1 * i as f32, 0.5, 0.6 - 1.2 * row as f32), 0.5, 24);
            s.material = Some(materials.len() - 1);
            meshes.push(s);
        }
    }
    materials.push(Material {
        name: "lamp".into(),
        base_color: Vec4::new(0.1, 0.1, 0.1, 1.0),
        metallic: 0.0,
        roughness: 0.5,
        emissive: Vec3::new(4.0, 3.0, 1.5),
        ..Material::default()
    });
    let mut lamp = uv_sphere(Vec3::new(2.9, 0.25, -0.9), 0.25, 12);
    lamp.material = Some(materials.len() - 1);
    meshes.push(lamp);
    materials.push(Material {
        name: "ground".into(),
        base_color: Vec4::new(0.5, 0.5, 0.5, 1.0),
        metallic: 0.0,
        roughness: 0.8,
        ..Material::default()
    });
    let g =
        [Vec3::new(-3.5, 0.0, -2.0), Vec3::new(3.5, 0.0, -2.0), Vec3::new(3.5, 0.0, 2.0), Vec3::new(-3.5, 0.0, 2.0)];
    let mut ground = Mesh::new("ground", g.to_vec(), vec![0, 2, 1, 0, 3, 2]);
    ground.normals = vec![Vec3::Y; 4];
    ground.uv0 = Some(vec![glam::Vec2::ZERO; 4]);
    // UV1 for a lightmap: the plane, x and z mapped onto [0, 1]².
    ground.uv1 = Some(g.iter().map(|p| glam::Vec2::new((p.x + 3.5) / 7.0, (p.z + 2.0) / 4.0)).collect());
    ground.material = Some(materials.len() - 1);
    meshes.push(ground);
    Scene { meshes, materials, textures: Vec::new() }
}

/// The inside corner of three 4 × 4 squares meeting at the origin (the
/// floor y = 0 and the walls x = 0 and z = 0, facing into the corner): the
/// closed-form scene of ambient occlusion (¼ of the hemisphere open at the
/// corner, ½ along an edge, all of it far from the walls).
pub fn inside_corner() -> crate::mesh::Scene {
    use crate::mesh::{Mesh, Scene};
    let quad = |name: &str, p: [Vec3; 4], n: Vec3| {
        let mut m = Mesh::new(name, p.to_vec(), vec![0, 1, 2, 0, 2, 3]);
        m.normals = vec![n; 4];
        m
    };
    let s = 4.0;
    Scene {
        meshes: vec![
            quad("floor", [Vec3::ZERO, Vec3::new(0.0, 0.0, s), Vec3::new(s, 0.0, s), Vec3::new(s, 0.0, 0.0)], Vec3::Y),
            quad("wall x", [Vec3::ZERO, Vec3::new(0.0, s, 0.0), Vec3::new(0.0, s, s), Vec3::new(0.0, 0.0, s)], Vec3::X),
            quad("wall z", [Vec3::ZERO, Vec3::new(s, 0.0, 0.0), Vec3::new(s, s, 0.0), Vec3::new(0.0, s, 0.0)], Vec3::Z),
        ],
        ..Default::default()
    }
}

/// A cup (the seed's "reflective cup" stand-in): a lathed profile — outer
/// wall, rounded rim, inner wall, bottom — `around` segments around and
/// about `profile` points up the profile, `2 · around · (profile − 1)`
/// triangles (160 × 81 gives the seed's ≈ 25.6K). Height 1, radius 0.4,
/// standing on y = 0, smooth normals; a glossy white glaze.
pub fn cup(around: u32, profile: u32) -> crate::mesh::Scene {
    use crate::mesh::{Material, Mesh, Scene};
    let around = around.max(3);
    let k = profile.max(8) as usize;
    // The profile (radius, height) from the outer bottom edge over the rim
    // to the inner centre of the bottom.
    let mut prof: Vec<(f32, f32)> = Vec::with_capacity(k);
    let (r_out, r_in, wall, h) = (0.4f32, 0.36f32, 0.04f32, 1.0f32);
    let quarter = k / 4;
    for i in 0..quarter {
        let t = i as f32 / quarter as f32;
        prof.push((r_out * (0.8 + 0.2 * t), h * t)); // outer wall, widening
    }
    for i in 0..quarter {
        let a = std::f32::consts::PI * i as f32 / quarter as f32;
        prof.push((r_out - 0.5 * wall * (1.0 - a.cos()), h + 0.5 * wall * a.sin())); // rim
    }
    for i in 0..quarter {
        let t = i as f32 / quarter as f32;
        prof.push((r_in * (1.0 - 0.2 * t), h - (h - wall) * t)); // inner wall
    }
    let rest = k - prof.len();
    for i in 0..rest {
        let t = (i + 1) as f32 / rest as f32;
        prof.push((r_in * 0.8 * (1.0 - t), wall)); // inner bottom
    }
    let mut positions = Vec::with_capacity(prof.len() * around as usize);
    for &(r, y) in &prof {
        for j in 0..around {
            let a = std::f32::consts::TAU * j as f32 / around as f32;
            positions.push(Vec3::new(r * a.cos(), y, r * a.sin()));
        }
    }
    let mut indices = Vec::new();
    for i in 0..prof.len() as u32 - 1 {
        for j in 0..around {
            let (a, b) = (i * around + j, i * around + (j + 1) % around);
            let (c, d) = (a + around, b + around);
            indices.extend_from_slice(&[a, c, b, b, c, d]);
        }
    }
    let mut m = Mesh::new("cup", positions, indices);
    m.generate_normals();
    let glaze = Material {
        name: "glaze".into(),
        base_color: glam::Vec4::new(0.9, 0.9, 0.88, 1.0),
        roughness: 0.15,
        ..Material::default()
    };
    m.material = Some(0);
    Scene { meshes: vec![m], materials: vec![glaze], ..Default::default() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cup_has_the_seeds_triangle_count() {
        let c = cup(160, 81);
        assert_eq!(c.triangle_count(), 2 * 160 * 80);
        let b = c.bounds();
        assert!((b.max.y - 1.02).abs() < 0.01 && b.min.y.abs() < 1e-6, "{b:?}");
    }

    #[test]
    fn the_wavelet_is_vtks_formula() {
        // At its centre 255 + 5 cos 0 = 260; the range stays near VTK's
        // default wavelet's 37.3531 … 276.829 (it depends on the extent).
        let w = wavelet(22);
        assert_eq!(w.dims(), [22; 3]);
        let c = w.voxel(10, 10, 10);
        assert!((c - 260.0).abs() < 1e-4, "{c}");
        let small = {
            // Extent −10 … 10 is 21 points; ours is even-sized, so check the
            // formula at its corner (−10/21 on every axis) instead.
            let x = 10.0f64 / 21.0;
            255.0 * (-(3.0 * x * x) * 2.0).exp()
                + (10.0 * (60.0 * x).sin()) as f32 as f64
                + (18.0 * (30.0 * x).sin()) as f32 as f64
                + (5.0 * (40.0 * x).cos()) as f32 as f64
        };
        let corner = w.voxel(0, 0, 0) as f64;
        assert!((corner - small).abs() < 1e-4, "{corner} vs {small}");
        let (lo, hi) = wavelet(64).range();
        assert!((20.0..50.0).contains(&lo) && (260.0..300.0).contains(&hi), "{lo} … {hi}");
    }

    #[test]
    fn the_corner_faces_into_itself() {
        let c = inside_corner();
        for m in &c.meshes {
            let t = &m.indices;
            let (a, b, d) = (m.positions[t[0] as usize], m.positions[t[1] as usize], m.positions[t[2] as usize]);
            let n = (b - a).cross(d - a).normalize();
            assert!((n - m.normals[0]).length() < 1e-6, "{}: winding {n} vs normal {}", m.name, m.normals[0]);
            assert!(n.dot(Vec3::splat(1.0)) > 0.0, "{} faces the corner's open side", m.name);
        }
    }

    #[test]
    fn shepp_logan_has_expected_levels() {
        let v = shepp_logan(32);
        assert_eq!(v.dims(), [32; 3]);
        // Centre of the skull: outer 1.0 + inner -0.8 = 0.2 → 200.
        assert_eq!(v.voxel(16, 16, 16), 200.0);
        // Corner: outside → 0. Skull shell at the top of y: 1.0 → 1000.
        assert_eq!(v.voxel(0, 0, 0), 0.0);
        let (lo, hi) = v.range();
        assert_eq!((lo, hi), (0.0, 1000.0));
    }

    #[test]
    fn sky_is_two_to_one_with_a_sun() {
        let s = sky(64);
        assert_eq!((s.width(), s.height()), (64, 32));
        let peak = s.pixels().iter().map(|p| p[0]).fold(0.0f32, f32::max);
        assert_eq!(peak, 2000.0);
        // Ground below the horizon is dimmer than the sky above it.
        assert!(s.get(10, 30)[2] < s.get(10, 2)[2]);
    }

    #[test]
    fn marschner_lobb_closed_form() {
        // At the origin: r = 0 → ρr = cos(2π·6) = 1; z = 0 → (1 + 0.5) / 2.5 = 0.6.
        assert!((marschner_lobb_at(0.0, 0.0, 0.0) - 0.6).abs() < 1e-6);
        let v = marschner_lobb(16);
        let (lo, hi) = v.range();
        assert!(lo >= 0.0 && hi <= 1.0);
    }

    #[test]
    fn the_shadow_rooms_walls_leave_exactly_their_windows_open() {
        let area = |r: &ShadowRoom| -> f32 {
            r.statics
                .meshes
                .iter()
                .filter(|m| m.name == "wall -z")
                .flat_map(|m| {
                    m.indices.chunks(3).map(move |t| {
                        (m.positions[t[0] as usize], m.positions[t[1] as usize], m.positions[t[2] as usize])
                    })
                })
                .map(|(a, b, c)| 0.5 * (b - a).cross(c - a).length())
                .sum()
        };
        let room = shadow_room(true, false);
        assert!((area(&room) - (8.0 * 3.0 - 2.0 * 2.0 * 1.4)).abs() < 1e-3, "{}", area(&room));
        assert!((area(&shadow_room(false, false)) - 24.0).abs() < 1e-3);
        assert_eq!(area(&shadow_room(true, true)), 0.0);
        let g = shadow_gallery();
        assert!((area(&g) - (12.0 * 4.0 - 5.0 * 0.9 * 2.4)).abs() < 1e-3, "{}", area(&g));
        for r in [&room, &g] {
            r.statics.validate().unwrap();
            assert!(r.dynamics.iter().all(|m| m.name.starts_with("dynamic") && m.validate().is_ok()));
            let (lo, hi) = r.bbox;
            assert!(r.light.z < lo.z && r.capture.cmpgt(lo).all() && r.capture.cmplt(hi).all());
        }
        // The box is closed and wound outwards: its signed volume is its volume.
        let cube = &g.dynamics[1];
        let vol: f32 = cube
            .indices
            .chunks(3)
            .map(|t| {
                cube.positions[t[0] as usize].dot(cube.positions[t[1] as usize].cross(cube.positions[t[2] as usize]))
                    / 6.0
            })
            .sum();
        assert!((vol - 0.9f32.powi(3)).abs() < 1e-3, "the box's signed volume {vol}");
    }

    #[test]
    fn uv_sphere_is_a_valid_closed_sphere() {
        let c = Vec3::new(1.0, -2.0, 0.5);
        let m = uv_sphere(c, 2.0, 8);
        m.validate().unwrap();
        assert_eq!(m.triangle_count(), 16 * (2 * 8 - 2));
        for (p, n) in m.positions.iter().zip(&m.normals) {
            assert!(((*p - c).length() - 2.0).abs() < 1e-5);
            assert!((*n - (*p - c) / 2.0).length() < 1e-5);
        }
        // Counter-clockwise seen from outside: every face normal points away from the centre.
        for t in m.indices.chunks(3) {
            let [a, b, d] = [0, 1, 2].map(|k| m.positions[t[k] as usize]);
            let fnorm = (b - a).cross(d - a);
            assert!(fnorm.dot((a + b + d) / 3.0 - c) > 0.0);
        }
        let s = material_spheres();
        s.validate().unwrap();
        assert_eq!(s.meshes.len(), 12);
    }
}

/// The built-in scene of the local-cubemap soft shadows (like ARM's demo): a
/// room with windows and an area light outside.
#[derive(Debug, Clone)]
pub struct ShadowRoom {
    /// What does not move: the room's floor, ceiling and walls (the −Z wall
    /// with two windows, 2 × 1.4 m openings).
    pub statics: crate::mesh::Scene,
    /// What moves: a sphere on the floor in the sunlight (its shadow comes
    /// from a shadow map, the hybrid's other half). Same materials as
    /// `statics`.
    pub dynamics: Vec<crate::mesh::Mesh>,
    /// Centre of the spherical area light, outside the windows.
    pub light: Vec3,
    /// Its radius.
    pub light_radius: f32,
    /// The room's box (the local cubemap's proxy geometry).
    pub bbox: (Vec3, Vec3),
    /// Where the local cubemap is captured: the room's centre.
    pub capture: Vec3,
}

/// [`ShadowRoom`]: an 8 × 3 × 8 m room, floor at y = 0, with two windows in
/// the −Z wall (`windows == false`: the wall is solid; `open_wall == true`:
/// there is no −Z wall at all), a light of radius 0.6 at (1.5, 4.5, −9)
/// shining in, and a sphere of radius 0.5 on the floor in its light (the
/// mesh `dynamic ball`).
pub fn shadow_room(windows: bool, open_wall: bool) -> ShadowRoom {
    let (lo, hi) = (Vec3::new(-4.0, 0.0, -4.0), Vec3::new(4.0, 3.0, 4.0));
    let openings: &[[f32; 4]] = match (open_wall, windows) {
        (true, _) => &[[lo.x, hi.x, lo.y, hi.y]],
        (false, true) => &[[-2.6, -0.6, 1.0, 2.4], [0.6, 2.6, 1.0, 2.4]],
        (false, false) => &[],
    };
    let (statics, ball) = walled_room(lo, hi, openings);
    let mut dynamics = vec![uv_sphere(Vec3::new(0.9, 0.5, -0.6), 0.5, 16)];
    dynamics[0].name = "dynamic ball".into();
    dynamics[0].material = ball;
    ShadowRoom {
        statics,
        dynamics,
        light: Vec3::new(1.5, 4.5, -9.0),
        light_radius: 0.6,
        bbox: (lo, hi),
        capture: Vec3::new(0.0, 1.5, 0.0),
    }
}

/// A second interior for the local-cubemap shadows: a 12 × 4 × 6 m gallery
/// with five tall windows (0.9 × 2.4 m) in its −Z wall, a light of radius
/// 0.5 low on the left outside, and two moving objects on the floor (the
/// meshes `dynamic ball` and `dynamic box`).
pub fn shadow_gallery() -> ShadowRoom {
    let (lo, hi) = (Vec3::new(-6.0, 0.0, -3.0), Vec3::new(6.0, 4.0, 3.0));
    let openings: Vec<[f32; 4]> =
        [-4.8f32, -2.4, 0.0, 2.4, 4.8].iter().map(|&x| [x - 0.45, x + 0.45, 0.9, 3.3]).collect();
    let (statics, ball) = walled_room(lo, hi, &openings);
    let mut sphere = uv_sphere(Vec3::new(-1.2, 0.6, -0.4), 0.6, 16);
    sphere.name = "dynamic ball".into();
    sphere.material = ball;
    let mut cube = crate::mesh::Mesh::new("dynamic box", Vec::new(), Vec::new());
    let (c, h) = (Vec3::new(2.2, 0.45, 0.4), 0.45);
    for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)] {
        let n = Vec3::from_array(std::array::from_fn(|k| if k == axis { sign } else { 0.0 }));
        let u = Vec3::from_array(std::array::from_fn(|k| if k == (axis + 1) % 3 { 1.0 } else { 0.0 }));
        let v = n.cross(u);
        let base = cube.positions.len() as u32;
        for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            cube.positions.push(c + h * (n + a * u + b * v));
            cube.normals.push(n);
        }
        cube.indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    cube.material = ball;
    ShadowRoom {
        statics,
        dynamics: vec![sphere, cube],
        light: Vec3::new(-2.5, 5.0, -10.0),
        light_radius: 0.5,
        bbox: (lo, hi),
        capture: Vec3::new(0.0, 2.0, 0.0),
    }
}

/// The static part of a shadow room: floor, ceiling and walls of the box
/// `lo … hi` facing inwards, the −Z wall in strips around `openings`
/// ([x0, x1, y0, y1] each, disjoint, sorted by x, all one height band or
/// the whole wall), and the index of the material for moving objects.
fn walled_room(lo: Vec3, hi: Vec3, openings: &[[f32; 4]]) -> (crate::mesh::Scene, Option<usize>) {
    use crate::mesh::{Material, Mesh, Scene};
    use glam::Vec4;
    let material = |name: &str, c: [f32; 3]| Material {
        name: name.into(),
        base_color: Vec4::new(c[0], c[1], c[2], 1.0),
        metallic: 0.0,
        roughness: 0.9,
        ..Material::default()
    };
    let materials = vec![
        material("wall", [0.7, 0.68, 0.64]),
        material("floor", [0.5, 0.36, 0.22]),
        material("ceiling", [0.8, 0.8, 0.8]),
        material("ball", [0.2, 0.35, 0.7]),
    ];
    // A rectangle from `o` along `a` and `b`, facing `a × b`.
    let rect = |name: &str, o: Vec3, a: Vec3, b: Vec3, mat: usize| {
        let mut m = Mesh::new(name, vec![o, o + a, o + a + b, o + b], vec![0, 1, 2, 0, 2, 3]);
        m.normals = vec![a.cross(b).normalize(); 4];
        m.material = Some(mat);
        m
    };
    let (w, h) = (hi.x - lo.x, hi.y - lo.y);
    let mut meshes = vec![
        rect("floor", lo, Vec3::new(0.0, 0.0, hi.z - lo.z), Vec3::new(w, 0.0, 0.0), 1),
        rect("ceiling", Vec3::new(lo.x, hi.y, lo.z), Vec3::new(w, 0.0, 0.0), Vec3::new(0.0, 0.0, hi.z - lo.z), 2),
        rect("wall +z", Vec3::new(lo.x, lo.y, hi.z), Vec3::new(0.0, h, 0.0), Vec3::new(w, 0.0, 0.0), 0),
        rect("wall -x", lo, Vec3::new(0.0, h, 0.0), Vec3::new(0.0, 0.0, hi.z - lo.z), 0),
        rect("wall +x", Vec3::new(hi.x, lo.y, lo.z), Vec3::new(0.0, 0.0, hi.z - lo.z), Vec3::new(0.0, h, 0.0), 0),
    ];
    // The −Z wall (facing +Z) in strips around the openings.
    let wall = |x0: f32, x1: f32, y0: f32, y1: f32| {
        rect("wall -z", Vec3::new(x0, y0, lo.z), Vec3::new(x1 - x0, 0.0, 0.0), Vec3::new(0.0, y1 - y0, 0.0), 0)
    };
    match openings.first() {
        None => meshes.push(wall(lo.x, hi.x, lo.y, hi.y)),
        Some(&[x0, x1, y0, y1]) if openings.len() == 1 && x0 <= lo.x && x1 >= hi.x && y0 <= lo.y && y1 >= hi.y => {}
        Some(&[_, _, sill, lintel]) => {
            meshes.push(wall(lo.x, hi.x, lo.y, sill));
            meshes.push(wall(lo.x, hi.x, lintel, hi.y));
            let mut x = lo.x;
            for o in openings {
                meshes.push(wall(x, o[0], sill, lintel));
                x = o[1];
            }
            meshes.push(wall(x, hi.x, sill, lintel));
        }
    }
    (Scene { meshes, materials, textures: Vec::new() }, Some(3))
}
