//! Environment capture with a phone: the camera model of a capture frame and
//! the camera response curves.
//!
//! Conventions (the contract of capture manifests, `docs/capture.md`):
//!
//! - world: +Y up, right-handed;
//! - camera: looks down −Z with +Y up and +X right; a frame's
//!   `orientation` is the unit quaternion mapping camera-frame vectors to
//!   world;
//! - pixel `(u, v)`, `v` downwards, has the camera ray
//!   `normalize(((u + 0.5 − cx) / fx, −(v + 0.5 − cy) / fy, −1))`
//!   ([`Pinhole::ray`]; [`Pinhole::project`] is its inverse);
//! - equirectangular maps as in [`crate::env`]: row 0 at +Y, the image
//!   centre at −Z, `u = 0.5 + atan2(d.x, −d.z) / 2π`, `v = acos(d.y) / π`.

use glam::{Quat, Vec2, Vec3};

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Focal length along x, pixels.
    pub fx: f32,
    /// Focal length along y, pixels.
    pub fy: f32,
    /// Principal point x, pixels (from the left edge of pixel 0).
    pub cx: f32,
    /// Principal point y, pixels (from the top edge of row 0).
    pub cy: f32,
}

impl Pinhole {
    /// The centred pinhole of a `width × height` image with horizontal
    /// field of view `hfov_deg` and square pixels.
    pub fn from_fov(width: u32, height: u32, hfov_deg: f32) -> Pinhole {
        let f = width as f32 * 0.5 / (hfov_deg.to_radians() * 0.5).tan();
        Pinhole { fx: f, fy: f, cx: width as f32 * 0.5, cy: height as f32 * 0.5 }
    }

    /// The unit camera-frame ray of pixel `(u, v)` (integer coordinates are
    /// pixel corners; the centre of pixel `(i, j)` is `(i, j)` here, the
    /// `+ 0.5` is applied inside).
    pub fn ray(&self, u: f32, v: f32) -> Vec3 {
        Vec3::new((u + 0.5 - self.cx) / self.fx, -(v + 0.5 - self.cy) / self.fy, -1.0).normalize()
    }

    /// The pixel `(u, v)` a camera-frame direction projects to (the inverse
    /// of [`Pinhole::ray`]), or `None` behind the camera.
    pub fn project(&self, c: Vec3) -> Option<Vec2> {
        if c.z >= -1e-6 {
            return None;
        }
        let x = c.x / -c.z;
        let y = c.y / -c.z;
        Some(Vec2::new(x * self.fx + self.cx - 0.5, -y * self.fy + self.cy - 0.5))
    }

    /// Horizontal field of view in degrees of a `width`-pixel image.
    pub fn hfov_deg(&self, width: u32) -> f32 {
        let half = (width as f32 * 0.5) / self.fx;
        2.0 * half.atan().to_degrees()
    }
}

/// One frame's camera: orientation (camera → world) and intrinsics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameCamera {
    /// Camera-to-world rotation.
    pub orientation: Quat,
    /// Intrinsics.
    pub pinhole: Pinhole,
}

impl FrameCamera {
    /// World direction of pixel `(u, v)`.
    pub fn world_ray(&self, u: f32, v: f32) -> Vec3 {
        self.orientation * self.pinhole.ray(u, v)
    }

    /// Pixel of world direction `d`, or `None` behind the camera.
    pub fn project_world(&self, d: Vec3) -> Option<Vec2> {
        self.pinhole.project(self.orientation.inverse() * d)
    }
}

/// A camera response: linear scene value (relative exposure applied, 1 =
/// the sensor's white point) ↔ encoded value in 0…1.
#[derive(Debug, Clone, PartialEq)]
pub enum Response {
    /// The sRGB transfer function (IEC 61966-2-1).
    Srgb,
    /// A pure power law `x^(1/γ)`.
    Gamma(f32),
    /// Linear (a RAW-like camera).
    Linear,
    /// A film-like S curve (toe and shoulder), the kind of tone curve a phone
    /// applies: `x^(1/2.2)` through a smoothstep-like contrast curve.
    Filmic,
    /// A table of 256 linear values, one per 8-bit code, increasing
    /// (recovered, e.g. by Debevec–Malik).
    Table(Box<[f32; 256]>),
}

impl Response {
    /// Parses `srgb`, `linear`, `filmic`, `gammaG` / `gamma G` (e.g.
    /// `gamma2.2`).
    pub fn parse(s: &str) -> Option<Response> {
        match s {
            "srgb" => Some(Response::Srgb),
            "linear" => Some(Response::Linear),
            "filmic" => Some(Response::Filmic),
            _ => {
                let g: f32 = s.strip_prefix("gamma")?.trim().parse().ok()?;
                (g.is_finite() && (0.2..=10.0).contains(&g)).then_some(Response::Gamma(g))
            }
        }
    }

    /// The name [`Response::parse`] reads back (`table` for a table).
    pub fn name(&self) -> String {
        match self {
            Response::Srgb => "srgb".into(),
            Response::Gamma(g) => format!("gamma{g}"),
            Response::Linear => "linear".into(),
            Response::Filmic => "filmic".into(),
            Response::Table(_) => "table".into(),
        }
    }

    /// Encodes a linear value (clamped to 0…1) to 0…1.
    pub fn encode(&self, x: f32) -> f32 {
        let x = x.clamp(0.0, 1.0);
        match self {
            Response::Srgb => {
                if x <= 0.003_130_8 {
                    12.92 * x
                } else {
                    1.055 * x.powf(1.0 / 2.4) - 0.055
                }
            }
            Response::Gamma(g) => x.powf(1.0 / g),
            Response::Linear => x,
            Response::Filmic => {
                let y = x.powf(1.0 / 2.2);
                // A gentle S: blend with smoothstep, still strictly increasing.
                0.6 * y + 0.4 * y * y * (3.0 - 2.0 * y)
            }
            Response::Table(t) => {
                // Inverse of the table by binary search on the codes.
                let i = t.partition_point(|&v| v < x);
                if i == 0 {
                    return 0.0;
                }
                if i >= 256 {
                    return 1.0;
                }
                let (a, b) = (t[i - 1], t[i]);
                let f = if b > a { (x - a) / (b - a) } else { 0.0 };
                ((i - 1) as f32 + f) / 255.0
            }
        }
    }

    /// Decodes an encoded value in 0…1 to linear.
    pub fn decode(&self, y: f32) -> f32 {
        let y = y.clamp(0.0, 1.0);
        match self {
            Response::Srgb => {
                if y <= 0.040_45 {
                    y / 12.92
                } else {
                    ((y + 0.055) / 1.055).powf(2.4)
                }
            }
            Response::Gamma(g) => y.powf(*g),
            Response::Linear => y,
            Response::Filmic => {
                // Invert the monotone S curve by bisection, then the power.
                let (mut lo, mut hi) = (0.0f32, 1.0f32);
                for _ in 0..30 {
                    let m = 0.5 * (lo + hi);
                    let v = 0.6 * m + 0.4 * m * m * (3.0 - 2.0 * m);
                    if v < y {
                        lo = m;
                    } else {
                        hi = m;
                    }
                }
                (0.5 * (lo + hi)).powf(2.2)
            }
            Response::Table(t) => {
                let p = y * 255.0;
                let i = (p.floor() as usize).min(254);
                let f = p - i as f32;
                t[i] + (t[i + 1] - t[i]) * f
            }
        }
    }

    /// The 256-entry decoding table of 8-bit codes.
    pub fn decode_table(&self) -> [f32; 256] {
        std::array::from_fn(|i| self.decode(i as f32 / 255.0))
    }
}

/// The merge weight of an 8-bit code: a hat that trusts mid-tones, is zero
/// within `clip` codes of either end (clipped highlights, noisy shadows)
/// and peaks at 1 in the middle.
pub fn code_weight(code: f32, clip: f32) -> f32 {
    let lo = clip;
    let hi = 255.0 - clip;
    if code <= lo || code >= hi {
        return 0.0;
    }
    let t = (code - lo) / (hi - lo);
    // sin-like hat, flatter than a triangle near the middle.
    (std::f32::consts::PI * t).sin()
}

/// Rec. 709 luminance of a linear RGB triple.
pub fn luminance(c: [f32; 3]) -> f32 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// The rotation angle of a unit quaternion in degrees (0…180).
pub fn rotation_angle_deg(q: Quat) -> f32 {
    let v = Vec3::new(q.x, q.y, q.z).length();
    (2.0 * v.atan2(q.w.abs())).to_degrees()
}

/// The angle in degrees between two orientations.
pub fn orientation_error_deg(a: Quat, b: Quat) -> f32 {
    rotation_angle_deg(a.inverse() * b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_and_project_are_inverse() {
        let p = Pinhole { fx: 300.0, fy: 310.0, cx: 160.0, cy: 118.0 };
        for &(u, v) in &[(0.0, 0.0), (159.5, 117.5), (319.0, 239.0), (17.25, 200.5)] {
            let r = p.ray(u, v);
            assert!((r.length() - 1.0).abs() < 1e-5);
            let back = p.project(r).unwrap();
            assert!((back.x - u).abs() < 1e-3 && (back.y - v).abs() < 1e-3, "{u},{v} → {back}");
        }
        // The principal point looks down −Z; v grows downwards (−Y).
        assert!((p.ray(159.5, 117.5) - Vec3::NEG_Z).length() < 1e-6);
        assert!(p.ray(159.5, 0.0).y > 0.0);
        assert!(p.ray(319.0, 117.5).x > 0.0);
        assert!(p.project(Vec3::Z).is_none());
    }

    #[test]
    fn fov_round_trips() {
        let p = Pinhole::from_fov(640, 480, 60.0);
        assert!((p.hfov_deg(640) - 60.0).abs() < 1e-3);
    }

    #[test]
    fn responses_invert_and_increase() {
        for r in [Response::Srgb, Response::Gamma(2.2), Response::Linear, Response::Filmic] {
            let mut last = -1.0;
            for i in 0..=100 {
                let x = i as f32 / 100.0;
                let y = r.encode(x);
                assert!(y > last || i == 0, "{r:?} not increasing at {x}");
                last = y;
                assert!((r.decode(y) - x).abs() < 2e-4, "{r:?}: decode(encode({x})) = {}", r.decode(y));
            }
            let table = Response::Table(Box::new(r.decode_table()));
            for code in [3u32, 64, 128, 200, 252] {
                let y = code as f32 / 255.0;
                assert!((table.decode(y) - r.decode(y)).abs() < 1e-6);
                assert!((table.encode(r.decode(y)) - y).abs() < 1e-3);
            }
        }
        assert_eq!(Response::parse("gamma2.2"), Some(Response::Gamma(2.2)));
        assert_eq!(Response::parse("gamma 1.8"), Some(Response::Gamma(1.8)));
        assert_eq!(Response::parse("gammax"), None);
        assert_eq!(Response::parse("recover"), None);
    }

    #[test]
    fn weights_trust_midtones() {
        assert_eq!(code_weight(255.0, 4.0), 0.0);
        assert_eq!(code_weight(2.0, 4.0), 0.0);
        assert!((code_weight(127.5, 4.0) - 1.0).abs() < 1e-6);
        assert!(code_weight(128.0, 4.0) > code_weight(30.0, 4.0));
    }

    #[test]
    fn angles() {
        let q = Quat::from_rotation_y(0.1);
        assert!((rotation_angle_deg(q) - 0.1f32.to_degrees()).abs() < 1e-3);
        assert!((orientation_error_deg(q, Quat::IDENTITY) - 0.1f32.to_degrees()).abs() < 1e-3);
        assert!(orientation_error_deg(q, -q) < 1e-3);
    }
}
