//! Two-dimensional transfer functions over value × gradient magnitude
//! (Kniss, Kindlmann & Hansen 2002): colour and opacity from widgets placed
//! over the 2D histogram, rasterized into a table both ray casters read.
//!
//! Material boundaries form arches in the value × gradient-magnitude
//! histogram: a boundary between values `v0` and `v1` reaches its highest
//! gradient halfway between them. A 1D transfer function cannot separate a
//! boundary from a material whose value lies between its two sides; a
//! widget that covers the arch's top (high gradient) and leaves its feet
//! (low gradient) can. VTK takes such functions as an image
//! (`vtkVolumeProperty::SetTransferFunction2D`), ParaView edits them with
//! box widgets; mobivis's widgets are described by a few numbers, saved in
//! the transfer-function file:
//!
//! ```json
//! "tf2d": {
//!   "gradient_max": 1500,
//!   "widgets": [
//!     {"shape": "triangle", "value": 400, "width": 900, "gradient": [150, 1500],
//!      "color": [0.95, 0.9, 0.8], "opacity": 0.8},
//!     {"shape": "box", "value": [-600, -300], "gradient": [0, 60],
//!      "color": [0.8, 0.4, 0.3], "opacity": 0.05},
//!     {"shape": "gaussian", "value": 250, "gradient": 300, "sigma": [80, 120],
//!      "color": [1, 0.2, 0.2], "opacity": 0.6}
//!   ]
//! }
//! ```
//!
//! - Values are in the function's `units` (voxel values, or fractions of the
//!   value range); gradient magnitudes are in value units per mm (as
//!   `gradient_opacity`), the table spanning `0 … gradient_max` (larger
//!   magnitudes read its top row).
//! - `box`: `opacity` inside `value × gradient` (inclusive), 0 outside.
//! - `triangle` (Kniss's boundary widget): apex at `value` on gradient 0,
//!   widening linearly to `width` at `gradient[1]`; between `gradient[0]`
//!   and `gradient[1]` the opacity falls linearly from `opacity` on the
//!   centre line to 0 on the sides.
//! - `gaussian`: `opacity · exp(−½ (Δv/σv)² − ½ (Δg/σg)²)` around
//!   `(value, gradient)`.
//! - Overlapping widgets combine as independent absorbers: opacity
//!   `1 − Π(1 − aᵢ)`, colour the opacity-weighted mean.
//! - As in the 1D function, opacity is per voxel of thickness and corrected
//!   for the sample step in the table.
//!
//! A file with `tf2d` ignores its `color` and `opacity` points in composite
//! (they still colour MIP-like modes' window and give a histogram editor
//! its 1D view) and may not also have `gradient_opacity`.

use serde::{Deserialize, Serialize};

use crate::transfer::correct_opacity;

/// Value bins of the 2D table.
pub const TABLE2D_VALUES: usize = 512;
/// Gradient-magnitude bins of the 2D table.
pub const TABLE2D_GRADIENTS: usize = 128;
/// The most widgets a function holds.
pub const MAX_WIDGETS: usize = 256;

/// A region of the value × gradient-magnitude plane with a colour and an
/// opacity (the module documents each shape).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase", deny_unknown_fields)]
pub enum Widget {
    /// A rectangle of constant opacity.
    Box {
        /// Value range `[lo, hi]`.
        value: [f32; 2],
        /// Gradient-magnitude range `[lo, hi]`.
        gradient: [f32; 2],
        /// RGB in 0…1.
        color: [f32; 3],
        /// Opacity per voxel, 0…1.
        opacity: f32,
    },
    /// Kniss's triangle: apex at `value` on gradient 0, `width` wide at
    /// `gradient[1]`, cut below `gradient[0]`.
    Triangle {
        /// The boundary's value (the apex).
        value: f32,
        /// Full width at the top gradient.
        width: f32,
        /// Gradient-magnitude range `[lo, hi]`.
        gradient: [f32; 2],
        /// RGB in 0…1.
        color: [f32; 3],
        /// Opacity per voxel on the centre line, 0…1.
        opacity: f32,
    },
    /// A 2D Gaussian bump.
    Gaussian {
        /// Centre value.
        value: f32,
        /// Centre gradient magnitude.
        gradient: f32,
        /// Standard deviations `[σ value, σ gradient]`, both > 0.
        sigma: [f32; 2],
        /// RGB in 0…1.
        color: [f32; 3],
        /// Peak opacity per voxel, 0…1.
        opacity: f32,
    },
}

impl Widget {
    /// The widget's colour.
    pub fn color(&self) -> [f32; 3] {
        match self {
            Widget::Box { color, .. } | Widget::Triangle { color, .. } | Widget::Gaussian { color, .. } => *color,
        }
    }

    /// Opacity (per voxel, uncorrected) at value `v` (already mapped to
    /// voxel values with `map`) and gradient magnitude `g`.
    pub fn opacity_at(&self, v: f32, g: f32, map: impl Fn(f32) -> f32) -> f32 {
        match *self {
            Widget::Box { value, gradient, opacity, .. } => {
                let inside = (map(value[0])..=map(value[1])).contains(&v) && (gradient[0]..=gradient[1]).contains(&g);
                if inside { opacity } else { 0.0 }
            }
            Widget::Triangle { value, width, gradient, opacity, .. } => {
                if !(gradient[0]..=gradient[1]).contains(&g) || gradient[1] <= 0.0 {
                    return 0.0;
                }
                // The half width in voxel values at this gradient.
                let half = 0.5 * (map(value + width) - map(value)) * g / gradient[1];
                if half <= 0.0 {
                    return 0.0;
                }
                opacity * (1.0 - (v - map(value)).abs() / half).max(0.0)
            }
            Widget::Gaussian { value, gradient, sigma, opacity, .. } => {
                let sv = map(value + sigma[0]) - map(value);
                let dv = (v - map(value)) / sv;
                let dg = (g - gradient) / sigma[1];
                opacity * (-0.5 * (dv * dv + dg * dg)).exp()
            }
        }
    }

    /// Moves the widget by `dv` in value and `dg` in gradient magnitude
    /// (gradients stay ≥ 0).
    pub fn translate(&mut self, dv: f32, dg: f32) {
        match self {
            Widget::Box { value, gradient, .. } => {
                *value = value.map(|x| x + dv);
                let h = gradient[1] - gradient[0];
                gradient[0] = (gradient[0] + dg).max(0.0);
                gradient[1] = gradient[0] + h;
            }
            Widget::Triangle { value, gradient, .. } => {
                *value += dv;
                let h = gradient[1] - gradient[0];
                gradient[0] = (gradient[0] + dg).max(0.0);
                gradient[1] = gradient[0] + h;
            }
            Widget::Gaussian { value, gradient, .. } => {
                *value += dv;
                *gradient = (*gradient + dg).max(0.0);
            }
        }
    }

    /// Applies the linear map `map` (scale `scale`) to the widget's value
    /// positions and widths (a window/level edit).
    pub fn map_values(&mut self, map: impl Fn(f32) -> f32, scale: f32) {
        match self {
            Widget::Box { value, .. } => *value = value.map(&map),
            Widget::Triangle { value, width, .. } => {
                *value = map(*value);
                *width *= scale;
            }
            Widget::Gaussian { value, sigma, .. } => {
                *value = map(*value);
                sigma[0] *= scale;
            }
        }
    }

    /// Why the widget is invalid, if it is.
    pub fn problem(&self) -> Option<String> {
        let finite = |xs: &[f32]| xs.iter().all(|x| x.is_finite());
        let unit = |x: f32| (0.0..=1.0).contains(&x);
        let c = self.color();
        if !finite(&c) || !c.iter().all(|&x| unit(x)) {
            return Some(format!("colour {c:?} must have r, g, b in 0..1"));
        }
        let (ok, what) = match *self {
            Widget::Box { value, gradient, opacity, .. } => (
                finite(&value)
                    && finite(&gradient)
                    && value[0] <= value[1]
                    && 0.0 <= gradient[0]
                    && gradient[0] <= gradient[1]
                    && unit(opacity),
                "a box needs value lo ≤ hi, 0 ≤ gradient lo ≤ hi and opacity in 0..1",
            ),
            Widget::Triangle { value, width, gradient, opacity, .. } => (
                finite(&[value, width])
                    && finite(&gradient)
                    && width > 0.0
                    && 0.0 <= gradient[0]
                    && gradient[0] < gradient[1]
                    && unit(opacity),
                "a triangle needs width > 0, 0 ≤ gradient lo < hi and opacity in 0..1",
            ),
            Widget::Gaussian { value, gradient, sigma, opacity, .. } => (
                finite(&[value, gradient])
                    && finite(&sigma)
                    && sigma[0] > 0.0
                    && sigma[1] > 0.0
                    && gradient >= 0.0
                    && unit(opacity),
                "a gaussian needs sigma > 0, gradient ≥ 0 and opacity in 0..1",
            ),
        };
        (!ok).then(|| format!("{what} (got {self:?})"))
    }
}

/// A 2D transfer function: widgets over value × gradient magnitude, the
/// table's gradient axis spanning `0 … gradient_max`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tf2d {
    /// The top of the table's gradient axis (value units per mm), > 0.
    pub gradient_max: f32,
    /// The widgets (at least one).
    pub widgets: Vec<Widget>,
}

/// The rasterized 2D transfer function both casters read: `values ×
/// gradients` RGBA entries, row-major with value fastest, **premultiplied**
/// by opacity (step-corrected) so that bilinear reads do not bleed the
/// colour of empty cells; the reader divides the colour by the opacity.
/// Entry `(i, j)` is at value `range.0 + i / (values − 1) · span` and
/// gradient `j / (gradients − 1) · gradient_max`.
#[derive(Debug, Clone, PartialEq)]
pub struct Table2d {
    /// Value bins.
    pub values: usize,
    /// Gradient bins.
    pub gradients: usize,
    /// The gradient magnitude of the top row.
    pub gradient_max: f32,
    /// Premultiplied RGBA, `values · gradients` entries.
    pub rgba: Vec<[f32; 4]>,
}

impl Tf2d {
    /// Why the function is invalid, if it is.
    pub fn problem(&self) -> Option<String> {
        if !(self.gradient_max.is_finite() && self.gradient_max > 0.0) {
            return Some(format!("tf2d gradient_max {} must be positive", self.gradient_max));
        }
        if self.widgets.is_empty() || self.widgets.len() > MAX_WIDGETS {
            return Some(format!("tf2d needs 1 to {MAX_WIDGETS} widgets, not {}", self.widgets.len()));
        }
        self.widgets.iter().enumerate().find_map(|(i, w)| w.problem().map(|p| format!("tf2d widget {i}: {p}")))
    }

    /// Colour and opacity (uncorrected, not premultiplied) at voxel value
    /// `v` and gradient magnitude `g`; `map` takes positions in the
    /// function's units to voxel values.
    pub fn eval(&self, v: f32, g: f32, map: impl Fn(f32) -> f32 + Copy) -> [f32; 4] {
        let mut clear = 1.0f32;
        let mut weight = 0.0f32;
        let mut rgb = [0.0f32; 3];
        for w in &self.widgets {
            let a = w.opacity_at(v, g, map).clamp(0.0, 1.0);
            if a <= 0.0 {
                continue;
            }
            clear *= 1.0 - a;
            weight += a;
            let c = w.color();
            for k in 0..3 {
                rgb[k] += a * c[k];
            }
        }
        if weight <= 0.0 {
            return [0.0; 4];
        }
        [rgb[0] / weight, rgb[1] / weight, rgb[2] / weight, 1.0 - clear]
    }

    /// The table over the value `range`, opacity corrected for a step of
    /// `step_voxels` voxels.
    pub fn table(&self, range: (f32, f32), step_voxels: f32, map: impl Fn(f32) -> f32 + Copy) -> Table2d {
        let (nv, ng) = (TABLE2D_VALUES, TABLE2D_GRADIENTS);
        let span = range.1 - range.0;
        let step = step_voxels.max(1e-6);
        let mut rgba = Vec::with_capacity(nv * ng);
        for j in 0..ng {
            let g = j as f32 / (ng - 1) as f32 * self.gradient_max;
            for i in 0..nv {
                let v = range.0 + span * i as f32 / (nv - 1) as f32;
                let [r, gr, b, a] = self.eval(v, g, map);
                let a = correct_opacity(a, step);
                rgba.push([r * a, gr * a, b * a, a]);
            }
        }
        Table2d { values: nv, gradients: ng, gradient_max: self.gradient_max, rgba }
    }
}

impl Table2d {
    /// Bilinear read at `u` (0…1 over the value range) and gradient
    /// magnitude `g`, un-premultiplied: `[r, g, b, a]` with the colour
    /// divided by the opacity (0 where the opacity is 0). The shader's
    /// `tf2d_at` computes the same.
    pub fn lookup(&self, u: f32, g: f32) -> [f32; 4] {
        let (nv, ng) = (self.values as f32, self.gradients as f32);
        let x = u.clamp(0.0, 1.0) * (nv - 1.0);
        let y = (g / self.gradient_max).clamp(0.0, 1.0) * (ng - 1.0);
        let (i, j) = (x.floor().min(nv - 2.0), y.floor().min(ng - 2.0));
        let (fx, fy) = (x - i, y - j);
        let at = |di: usize, dj: usize| self.rgba[(j as usize + dj) * self.values + i as usize + di];
        let (e00, e10, e01, e11) = (at(0, 0), at(1, 0), at(0, 1), at(1, 1));
        let mut e = [0.0f32; 4];
        for k in 0..4 {
            let lo = e00[k] + (e10[k] - e00[k]) * fx;
            let hi = e01[k] + (e11[k] - e01[k]) * fx;
            e[k] = lo + (hi - lo) * fy;
        }
        let inv = if e[3] > 0.0 { 1.0 / e[3] } else { 0.0 };
        [e[0] * inv, e[1] * inv, e[2] * inv, e[3]]
    }

    /// For each value bin, its largest opacity over all gradients (the
    /// brick occupancy of a 2D function: a brick whose values all read zero
    /// in every row is empty whatever its gradients), as a 1D table.
    pub fn max_over_gradients(&self) -> Vec<[f32; 4]> {
        (0..self.values)
            .map(|i| {
                let a = (0..self.gradients).map(|j| self.rgba[j * self.values + i][3]).fold(0.0f32, f32::max);
                [0.0, 0.0, 0.0, a]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(x: f32) -> f32 {
        x
    }

    fn tf(widgets: Vec<Widget>) -> Tf2d {
        Tf2d { gradient_max: 100.0, widgets }
    }

    #[test]
    fn shapes_have_their_closed_forms() {
        let b = Widget::Box { value: [10.0, 20.0], gradient: [5.0, 50.0], color: [1.0, 0.0, 0.0], opacity: 0.4 };
        assert_eq!(b.opacity_at(15.0, 10.0, id), 0.4);
        assert_eq!(b.opacity_at(25.0, 10.0, id), 0.0);
        assert_eq!(b.opacity_at(15.0, 60.0, id), 0.0);
        let t = Widget::Triangle { value: 100.0, width: 40.0, gradient: [10.0, 80.0], color: [1.0; 3], opacity: 0.8 };
        // At g = 40 the half width is 20 · 40 / 80 = 10: 5 off centre is half.
        assert!((t.opacity_at(105.0, 40.0, id) - 0.4).abs() < 1e-6);
        assert!((t.opacity_at(100.0, 80.0, id) - 0.8).abs() < 1e-6);
        assert_eq!(t.opacity_at(111.0, 40.0, id), 0.0);
        assert_eq!(t.opacity_at(100.0, 5.0, id), 0.0, "below the cut");
        let g = Widget::Gaussian { value: 0.0, gradient: 50.0, sigma: [2.0, 10.0], color: [1.0; 3], opacity: 0.5 };
        assert!((g.opacity_at(0.0, 50.0, id) - 0.5).abs() < 1e-6);
        assert!((g.opacity_at(2.0, 60.0, id) - 0.5 * (-1.0f32).exp()).abs() < 1e-6);
        // Normalized units: the triangle's width maps with the range.
        let map = |x: f32| 1000.0 + x * 2000.0;
        let tn = Widget::Triangle { value: 0.5, width: 0.02, gradient: [10.0, 80.0], color: [1.0; 3], opacity: 0.8 };
        assert!((tn.opacity_at(2005.0, 40.0, map) - 0.4).abs() < 1e-4);
    }

    #[test]
    fn widgets_combine_as_independent_absorbers() {
        let a = Widget::Box { value: [0.0, 10.0], gradient: [0.0, 100.0], color: [1.0, 0.0, 0.0], opacity: 0.5 };
        let b = Widget::Box { value: [5.0, 10.0], gradient: [0.0, 100.0], color: [0.0, 0.0, 1.0], opacity: 0.25 };
        let f = tf(vec![a, b]);
        let e = f.eval(7.0, 20.0, id);
        assert!((e[3] - (1.0 - 0.5 * 0.75)).abs() < 1e-6);
        assert!((e[0] - 2.0 / 3.0).abs() < 1e-6 && (e[2] - 1.0 / 3.0).abs() < 1e-6, "{e:?}");
        assert_eq!(f.eval(20.0, 20.0, id), [0.0; 4]);
    }

    #[test]
    fn table_reads_back_colour_without_bleeding_and_corrects_opacity() {
        let f =
            tf(vec![Widget::Box { value: [0.25, 0.5], gradient: [0.0, 100.0], color: [0.2, 0.6, 1.0], opacity: 0.5 }]);
        let t = f.table((0.0, 1.0), 0.5, id);
        assert_eq!(t.rgba.len(), TABLE2D_VALUES * TABLE2D_GRADIENTS);
        // Half-voxel steps: the corrected opacity.
        let e = t.lookup(0.4, 50.0);
        assert!((e[3] - correct_opacity(0.5, 0.5)).abs() < 1e-5, "{e:?}");
        // At the box's edge the opacity falls, the colour stays the box's
        // (premultiplied storage: no blend with the empty cells' black).
        let edge = 0.25 - 0.3 / (TABLE2D_VALUES - 1) as f32;
        let e = t.lookup(edge, 50.0);
        assert!(e[3] > 0.0 && e[3] < correct_opacity(0.5, 0.5));
        for (k, c) in [0.2f32, 0.6, 1.0].iter().enumerate() {
            assert!((e[k] - c).abs() < 1e-5, "{e:?}");
        }
        assert_eq!(t.lookup(0.9, 50.0), [0.0; 4]);
        // The occupancy table holds the column maxima.
        let m = t.max_over_gradients();
        assert_eq!(m.len(), TABLE2D_VALUES);
        assert!(m[TABLE2D_VALUES / 3][3] > 0.0 && m[TABLE2D_VALUES - 1][3] == 0.0);
    }

    #[test]
    fn invalid_widgets_say_why() {
        let bad = [
            Widget::Box { value: [2.0, 1.0], gradient: [0.0, 1.0], color: [1.0; 3], opacity: 0.5 },
            Widget::Triangle { value: 0.0, width: 0.0, gradient: [0.0, 1.0], color: [1.0; 3], opacity: 0.5 },
            Widget::Gaussian { value: 0.0, gradient: 1.0, sigma: [0.0, 1.0], color: [1.0; 3], opacity: 0.5 },
            Widget::Gaussian { value: 0.0, gradient: 1.0, sigma: [1.0, 1.0], color: [2.0, 0.0, 0.0], opacity: 0.5 },
            Widget::Box { value: [0.0, 1.0], gradient: [0.0, 1.0], color: [1.0; 3], opacity: f32::NAN },
        ];
        for w in bad {
            assert!(w.problem().is_some(), "{w:?}");
        }
        assert!(tf(vec![]).problem().is_some());
        assert!(Tf2d { gradient_max: 0.0, ..tf(vec![]) }.problem().is_some());
    }

    #[test]
    fn translating_keeps_gradients_non_negative() {
        let mut w = Widget::Box { value: [0.0, 1.0], gradient: [5.0, 10.0], color: [1.0; 3], opacity: 0.5 };
        w.translate(2.0, -8.0);
        assert_eq!(w, Widget::Box { value: [2.0, 3.0], gradient: [0.0, 5.0], color: [1.0; 3], opacity: 0.5 });
    }
}
