//! Transfer functions: piecewise-linear colour and opacity over voxel values,
//! sampled into an RGBA lookup table with opacity corrected for the step.
//!
//! # File format
//!
//! A transfer function is a JSON object (the presets in `presets/` are
//! examples users can copy):
//!
//! ```json
//! {
//!   "name": "ct-bone",
//!   "description": "bone surfaces of a CT",
//!   "source": "3D Slicer presets.xml, CT-Bone",
//!   "units": "value",
//!   "color":   [[-3024, 0, 0, 0], [641.4, 0.906, 0.816, 0.553], [3071, 1, 1, 1]],
//!   "opacity": [[-3024, 0], [-16.4, 0], [641.4, 0.716], [3071, 0.706]],
//!   "shade": true
//! }
//! ```
//!
//! - `units`: `"value"` (positions are voxel values, e.g. Hounsfield units)
//!   or `"normalized"` (0 = the volume's minimum, 1 = its maximum).
//! - `color`: `[x, r, g, b]` with components in 0…1; `opacity`: `[x, a]`.
//!   Points need not be sorted; outside the first / last point the end
//!   values hold.
//! - Opacity is the opacity of a slab **one voxel thick** (the smallest
//!   spacing); the lookup table corrects it for the actual sample step with
//!   `a' = 1 − (1 − a)^step`.
//! - `shade` (default true): gradient Blinn–Phong shading in composite mode.
//! - `gradient_opacity` (optional): `[g, a]` points over the gradient
//!   magnitude `g` (voxel-value units per mm, as 3D Slicer's and VTK's
//!   gradient opacity): each sample's opacity is multiplied by it, which
//!   makes the function two-dimensional over value × gradient magnitude
//!   (separable) — flat regions fade, boundaries stay. As in VTK, it scales
//!   the step-corrected opacity. Its positions are gradient magnitudes in
//!   either `units`.
//! - `tf2d` (optional): a two-dimensional function over value × gradient
//!   magnitude made of widgets ([`crate::transfer2d`] documents it); in
//!   composite it replaces `color` and `opacity`.

use serde::{Deserialize, Serialize};

use crate::transfer2d::{Table2d, Tf2d, Widget};

/// Where positions of control points live.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TfUnits {
    /// Positions are voxel values (e.g. Hounsfield units).
    #[default]
    Value,
    /// Positions are fractions of the volume's value range.
    Normalized,
}

/// A transfer function: colour and opacity as piecewise-linear functions of
/// the voxel value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransferFunction {
    /// Short name (presets are looked up by it).
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// Where the values come from.
    #[serde(default)]
    pub source: String,
    /// Units of the control point positions.
    #[serde(default)]
    pub units: TfUnits,
    /// Colour control points `[x, r, g, b]`.
    pub color: Vec<[f32; 4]>,
    /// Opacity control points `[x, a]` (per voxel of thickness).
    pub opacity: Vec<[f32; 2]>,
    /// Gradient shading in composite mode.
    #[serde(default = "yes")]
    pub shade: bool,
    /// Opacity factor over the gradient magnitude `[g, a]` (value units per
    /// mm); empty: none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gradient_opacity: Vec<[f32; 2]>,
    /// A 2D function over value × gradient magnitude that replaces `color`
    /// and `opacity` in composite; `None`: the 1D function.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tf2d: Option<Tf2d>,
}

/// Entries of the gradient-opacity table ([`TransferFunction::gradient_table`]).
pub const GRADIENT_TABLE_SIZE: usize = 256;

fn yes() -> bool {
    true
}

/// Why a transfer function was rejected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TfError {
    /// Not valid JSON or not the documented shape.
    #[error("not a transfer function: {0}")]
    Json(String),
    /// No colour or no opacity points.
    #[error("transfer function '{0}' needs at least one colour and one opacity point")]
    Empty(String),
    /// A value is out of range or not finite.
    #[error("transfer function '{name}': {what}")]
    BadValue {
        /// The function's name.
        name: String,
        /// What is wrong.
        what: String,
    },
    /// No preset of that name.
    #[error("unknown preset '{0}' (known: {known})", known = PRESET_NAMES.join(", "))]
    UnknownPreset(String),
}

/// The built-in presets, by name.
pub const PRESET_NAMES: &[&str] = &[
    "ct-bone",
    "ct-soft-tissue",
    "ct-lung",
    "ct-muscle",
    "mr-default",
    "mip-grey",
    "ct-aaa",
    "ct-cardiac",
    "ct-chest-contrast",
    "ct-coronary",
    "mr-angio",
    "mr-t2-brain",
    "vtk-wavelet",
    "ct-boundaries-2d",
];

const PRESETS: &[(&str, &str)] = &[
    ("ct-bone", include_str!("../presets/ct-bone.json")),
    ("ct-soft-tissue", include_str!("../presets/ct-soft-tissue.json")),
    ("ct-lung", include_str!("../presets/ct-lung.json")),
    ("ct-muscle", include_str!("../presets/ct-muscle.json")),
    ("mr-default", include_str!("../presets/mr-default.json")),
    ("mip-grey", include_str!("../presets/mip-grey.json")),
    ("ct-aaa", include_str!("../presets/ct-aaa.json")),
    ("ct-cardiac", include_str!("../presets/ct-cardiac.json")),
    ("ct-chest-contrast", include_str!("../presets/ct-chest-contrast.json")),
    ("ct-coronary", include_str!("../presets/ct-coronary.json")),
    ("mr-angio", include_str!("../presets/mr-angio.json")),
    ("mr-t2-brain", include_str!("../presets/mr-t2-brain.json")),
    ("vtk-wavelet", include_str!("../presets/vtk-wavelet.json")),
    ("ct-boundaries-2d", include_str!("../presets/ct-boundaries-2d.json")),
];

impl TransferFunction {
    /// Parses and validates the JSON format documented on this module.
    pub fn from_json(text: &str) -> Result<Self, TfError> {
        let tf: TransferFunction = serde_json::from_str(text).map_err(|e| TfError::Json(e.to_string()))?;
        tf.validate()?;
        Ok(tf)
    }

    /// A built-in preset.
    pub fn preset(name: &str) -> Result<Self, TfError> {
        let (_, text) = PRESETS.iter().find(|(n, _)| *n == name).ok_or_else(|| TfError::UnknownPreset(name.into()))?;
        Self::from_json(text)
    }

    /// Checks counts, finiteness and ranges.
    pub fn validate(&self) -> Result<(), TfError> {
        if self.color.is_empty() || self.opacity.is_empty() {
            return Err(TfError::Empty(self.name.clone()));
        }
        let bad = |what: String| TfError::BadValue { name: self.name.clone(), what };
        if self.color.len() > 4096 || self.opacity.len() > 4096 {
            return Err(bad("more than 4096 control points".into()));
        }
        for p in &self.color {
            if !p.iter().all(|v| v.is_finite()) || p[1..].iter().any(|&c| !(0.0..=1.0).contains(&c)) {
                return Err(bad(format!("colour point {p:?} must be finite with r, g, b in 0..1")));
            }
        }
        for p in &self.opacity {
            if !p.iter().all(|v| v.is_finite()) || !(0.0..=1.0).contains(&p[1]) {
                return Err(bad(format!("opacity point {p:?} must be finite with a in 0..1")));
            }
        }
        if self.gradient_opacity.len() > 4096 {
            return Err(bad("more than 4096 gradient-opacity points".into()));
        }
        for p in &self.gradient_opacity {
            if !p.iter().all(|v| v.is_finite()) || p[0] < 0.0 || !(0.0..=1.0).contains(&p[1]) {
                return Err(bad(format!("gradient-opacity point {p:?} must have g ≥ 0 and a in 0..1")));
            }
        }
        if let Some(t) = &self.tf2d {
            if !self.gradient_opacity.is_empty() {
                return Err(
                    bad("tf2d and gradient_opacity exclude each other (a 2D function has the gradient)".into()),
                );
            }
            if let Some(p) = t.problem() {
                return Err(bad(p));
            }
        }
        Ok(())
    }

    /// Adds a widget to the 2D function (making one, its gradient axis up
    /// to `gradient_max`, when there is none); returns its index. Refused,
    /// the function unchanged, when the widget is invalid.
    pub fn add_widget(&mut self, w: Widget, gradient_max: f32) -> Result<usize, TfError> {
        let mut t = self.tf2d.clone().unwrap_or(Tf2d { gradient_max, widgets: vec![] });
        t.widgets.push(w);
        self.replace_tf2d(t)?;
        Ok(self.tf2d.as_ref().map_or(0, |t| t.widgets.len() - 1))
    }

    /// Moves widget `i` of the 2D function by `dv` in value (the function's
    /// units) and `dg` in gradient magnitude.
    pub fn move_widget(&mut self, i: usize, dv: f32, dg: f32) -> Result<(), TfError> {
        let mut t = self.tf2d_or_err(i)?;
        t.widgets[i].translate(dv, dg);
        self.replace_tf2d(t)
    }

    /// Removes widget `i`; removing the last one returns to the 1D function.
    pub fn remove_widget(&mut self, i: usize) -> Result<(), TfError> {
        let mut t = self.tf2d_or_err(i)?;
        t.widgets.remove(i);
        if t.widgets.is_empty() {
            self.tf2d = None;
            return Ok(());
        }
        self.replace_tf2d(t)
    }

    fn tf2d_or_err(&self, i: usize) -> Result<Tf2d, TfError> {
        let t = self.tf2d.clone().ok_or_else(|| TfError::BadValue {
            name: self.name.clone(),
            what: "no 2D transfer function (tf2d) to edit".into(),
        })?;
        self.check_index(i, t.widgets.len(), "tf2d widget")?;
        Ok(t)
    }

    /// Sets the 2D function to `t` if the result validates.
    fn replace_tf2d(&mut self, t: Tf2d) -> Result<(), TfError> {
        let old = self.tf2d.replace(t);
        if let Err(e) = self.validate() {
            self.tf2d = old;
            return Err(e);
        }
        Ok(())
    }

    /// The rasterized 2D function over the value `range`, opacity corrected
    /// for a step of `step_voxels` voxels; `None` without one.
    pub fn table2d(&self, range: (f32, f32), step_voxels: f32) -> Option<Table2d> {
        let map = |x: f32| self.to_value(x, range);
        self.tf2d.as_ref().map(|t| t.table(range, step_voxels, map))
    }

    /// A control-point position in the function's units as a voxel value of
    /// a volume whose value range is `range`.
    fn to_value(&self, x: f32, range: (f32, f32)) -> f32 {
        match self.units {
            TfUnits::Value => x,
            TfUnits::Normalized => range.0 + x * (range.1 - range.0),
        }
    }

    /// Adds an opacity point at `x` (the function's units) with opacity `a`,
    /// keeping the points sorted; a point already at `x` takes the new
    /// opacity. Returns the point's index.
    pub fn add_opacity_point(&mut self, x: f32, a: f32) -> Result<usize, TfError> {
        self.check_point(x, &[a])?;
        Ok(insert_sorted(&mut self.opacity, [x, a]))
    }

    /// Moves opacity point `i` to `x` with opacity `a` (it may pass its
    /// neighbours: the points stay sorted); returns its new index.
    pub fn move_opacity_point(&mut self, i: usize, x: f32, a: f32) -> Result<usize, TfError> {
        self.check_point(x, &[a])?;
        self.check_index(i, self.opacity.len(), "opacity")?;
        self.opacity.remove(i);
        Ok(insert_sorted(&mut self.opacity, [x, a]))
    }

    /// Removes opacity point `i` (the last point cannot go).
    pub fn remove_opacity_point(&mut self, i: usize) -> Result<(), TfError> {
        self.check_index(i, self.opacity.len(), "opacity")?;
        if self.opacity.len() == 1 {
            return Err(TfError::Empty(self.name.clone()));
        }
        self.opacity.remove(i);
        Ok(())
    }

    /// Adds a colour point at `x` with colour `rgb` (sorted; replaces a
    /// point at the same `x`); returns its index.
    pub fn add_color_point(&mut self, x: f32, rgb: [f32; 3]) -> Result<usize, TfError> {
        self.check_point(x, &rgb)?;
        Ok(insert_sorted(&mut self.color, [x, rgb[0], rgb[1], rgb[2]]))
    }

    /// Moves colour point `i` to `x` with colour `rgb`; returns its new index.
    pub fn move_color_point(&mut self, i: usize, x: f32, rgb: [f32; 3]) -> Result<usize, TfError> {
        self.check_point(x, &rgb)?;
        self.check_index(i, self.color.len(), "colour")?;
        self.color.remove(i);
        Ok(insert_sorted(&mut self.color, [x, rgb[0], rgb[1], rgb[2]]))
    }

    /// Removes colour point `i` (the last point cannot go).
    pub fn remove_color_point(&mut self, i: usize) -> Result<(), TfError> {
        self.check_index(i, self.color.len(), "colour")?;
        if self.color.len() == 1 {
            return Err(TfError::Empty(self.name.clone()));
        }
        self.color.remove(i);
        Ok(())
    }

    /// The span `(width, center)` of the control points, first to last of
    /// colour and opacity together (the function's units): the window/level
    /// a [`Self::set_window_level`] edit starts from.
    pub fn window_level(&self) -> (f32, f32) {
        let xs = self.color.iter().map(|p| p[0]).chain(self.opacity.iter().map(|p| p[0]));
        let (lo, hi) = xs.fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), x| (l.min(x), h.max(x)));
        (hi - lo, 0.5 * (lo + hi))
    }

    /// Window/level as a transfer-function edit (3D Slicer's shift and
    /// scale of a preset): every colour and opacity point moves by the one
    /// linear map that takes the points' span ([`Self::window_level`]) to
    /// `center ± width / 2`, so the shape of the function is kept. A function
    /// whose points all sit at one position spreads them over the window
    /// evenly. Refused (the function unchanged) unless `width > 0` and both
    /// are finite.
    pub fn set_window_level(&mut self, width: f32, center: f32) -> Result<(), TfError> {
        if !(width.is_finite() && center.is_finite() && width > 0.0) {
            return Err(TfError::BadValue {
                name: self.name.clone(),
                what: format!("window {width} / level {center}: the width must be positive and both finite"),
            });
        }
        let (w0, c0) = self.window_level();
        let lo = center - 0.5 * width;
        let map = |x: f32| if w0 > 0.0 { lo + (x - (c0 - 0.5 * w0)) / w0 * width } else { center };
        for p in &mut self.color {
            p[0] = map(p[0]);
        }
        for p in &mut self.opacity {
            p[0] = map(p[0]);
        }
        // The 2D function's values move with the points; widths scale.
        let scale = if w0 > 0.0 { width / w0 } else { 1.0 };
        if let Some(t) = &mut self.tf2d {
            for w in &mut t.widgets {
                w.map_values(map, scale);
            }
        }
        Ok(())
    }

    /// Replaces the colour points with the colour map `name` over the
    /// points' span (opacity is kept): `grey`, `cool-warm` (Moreland's
    /// diverging map, ParaView's default), `hot` (black–red–yellow–white) or
    /// `bone` (grey with a blue tint, as VTK's and MATLAB's). Unknown names
    /// are refused, the function unchanged.
    pub fn set_colormap(&mut self, name: &str) -> Result<(), TfError> {
        let stops: &[[f32; 4]] = match name {
            "grey" | "gray" => &[[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]],
            "cool-warm" => &[[0.0, 0.230, 0.299, 0.754], [0.5, 0.865, 0.865, 0.865], [1.0, 0.706, 0.016, 0.150]],
            "hot" => &[[0.0, 0.0, 0.0, 0.0], [0.375, 1.0, 0.0, 0.0], [0.75, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0]],
            "bone" => {
                &[[0.0, 0.0, 0.0, 0.0], [0.375, 0.319, 0.319, 0.444], [0.75, 0.652, 0.777, 0.777], [1.0, 1.0, 1.0, 1.0]]
            }
            _ => {
                return Err(TfError::BadValue {
                    name: self.name.clone(),
                    what: format!("unknown colour map '{name}' (use grey, cool-warm, hot or bone)"),
                });
            }
        };
        let (w, c) = self.window_level();
        let lo = c - 0.5 * w;
        self.color = stops.iter().map(|s| [lo + s[0] * w, s[1], s[2], s[3]]).collect();
        Ok(())
    }

    /// The gradient-opacity factor at gradient magnitude `g` (1 without
    /// gradient opacity): piecewise linear, the end values held.
    pub fn gradient_opacity_at(&self, g: f32) -> f32 {
        if self.gradient_opacity.is_empty() {
            return 1.0;
        }
        let mut pts: Vec<(f32, [f32; 1])> = self.gradient_opacity.iter().map(|p| (p[0], [p[1]])).collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        piecewise(&pts, g)[0]
    }

    /// The gradient-opacity table both casters read: [`GRADIENT_TABLE_SIZE`]
    /// factors at `g = i / (n − 1) · g_max`, and `g_max` (the last point's
    /// magnitude; beyond it the last factor holds). `None` without gradient
    /// opacity.
    pub fn gradient_table(&self) -> Option<(Vec<f32>, f32)> {
        if self.gradient_opacity.is_empty() {
            return None;
        }
        let g_max = self.gradient_opacity.iter().map(|p| p[0]).fold(0.0f32, f32::max).max(1e-6);
        let n = GRADIENT_TABLE_SIZE;
        Some(((0..n).map(|i| self.gradient_opacity_at(i as f32 / (n - 1) as f32 * g_max)).collect(), g_max))
    }

    /// The JSON text [`Self::from_json`] reads back to the same function
    /// (a transfer-function file users save and load).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a transfer function serializes")
    }

    fn check_point(&self, x: f32, values: &[f32]) -> Result<(), TfError> {
        if !x.is_finite() || values.iter().any(|v| !(0.0..=1.0).contains(v)) {
            return Err(TfError::BadValue {
                name: self.name.clone(),
                what: format!("point at {x} with {values:?}: x must be finite and values in 0..1"),
            });
        }
        let max = if values.len() == 1 { self.opacity.len() } else { self.color.len() };
        if max >= 4096 {
            return Err(TfError::BadValue { name: self.name.clone(), what: "more than 4096 control points".into() });
        }
        Ok(())
    }

    fn check_index(&self, i: usize, len: usize, what: &str) -> Result<(), TfError> {
        if i >= len {
            return Err(TfError::BadValue {
                name: self.name.clone(),
                what: format!("no {what} point {i} (there are {len})"),
            });
        }
        Ok(())
    }

    /// A greyscale ramp over a window of values: colour and opacity rise
    /// linearly from `lo` to `hi` (window/level as a transfer function).
    pub fn window_ramp(lo: f32, hi: f32) -> Self {
        let hi = if hi > lo { hi } else { lo + 1.0 };
        TransferFunction {
            name: "window".into(),
            description: format!("grey ramp over {lo}..{hi}"),
            source: "mobivis".into(),
            units: TfUnits::Value,
            color: vec![[lo, 0.0, 0.0, 0.0], [hi, 1.0, 1.0, 1.0]],
            opacity: vec![[lo, 0.0], [hi, 1.0]],
            shade: true,
            gradient_opacity: vec![],
            tf2d: None,
        }
    }

    /// Colour and opacity (uncorrected) at voxel value `v` of a volume whose
    /// value range is `range`.
    pub fn eval(&self, v: f32, range: (f32, f32)) -> [f32; 4] {
        let map = |x: f32| self.to_value(x, range);
        let mut c: Vec<(f32, [f32; 3])> = self.color.iter().map(|p| (map(p[0]), [p[1], p[2], p[3]])).collect();
        c.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut o: Vec<(f32, [f32; 1])> = self.opacity.iter().map(|p| (map(p[0]), [p[1]])).collect();
        o.sort_by(|a, b| a.0.total_cmp(&b.0));
        let rgb = piecewise(&c, v);
        let a = piecewise(&o, v);
        [rgb[0], rgb[1], rgb[2], a[0]]
    }

    /// The lookup table: `n` RGBA entries, entry `i` at value
    /// `range.0 + i / (n − 1) · (range.1 − range.0)`, opacity corrected for
    /// a sample step of `step_voxels` voxels. Samplers interpolate linearly
    /// between entries (the GPU with a linear-filtered texture, the CPU
    /// reference with [`lut_lookup`]).
    pub fn lut(&self, range: (f32, f32), n: usize, step_voxels: f32) -> Vec<[f32; 4]> {
        let n = n.max(2);
        let span = range.1 - range.0;
        let step = step_voxels.max(1e-6);
        (0..n)
            .map(|i| {
                let v = range.0 + span * i as f32 / (n - 1) as f32;
                let [r, g, b, a] = self.eval(v, range);
                [r, g, b, correct_opacity(a, step)]
            })
            .collect()
    }
}

/// The most colour (and, separately, opacity) points a transfer function
/// may have for the ray casters to evaluate it in closed form
/// ([`AnalyticTf`]) rather than through the lookup table.
pub const MAX_ANALYTIC_POINTS: usize = 8;

/// One linear piece of a transfer function in closed form: from `x` (table
/// coordinate u, 0…1 over the value range) the value rises by `delta` over
/// `1 / inv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    /// Where the piece starts (u).
    pub x: f32,
    /// One over its length in u (`f32::MAX` for a step).
    pub inv: f32,
    /// The rise of r, g, b (colour pieces) or of a (opacity pieces, in `[0]`).
    pub delta: [f32; 3],
}

/// A piecewise-linear transfer function in closed form, as both ray
/// casters evaluate it when it has at most [`MAX_ANALYTIC_POINTS`] colour
/// and opacity points: a sum of clamped ramps, exact where a lookup table
/// rounds to its entries, and cheaper on software rasterizers than two
/// dependent table reads (llvmpipe: the VTK wavelet frame 1.35× faster).
///
/// `value(u) = base + Σ clamp((u − x_i) · inv_i, 0, 1) · delta_i`, u in 0…1, for sorted
/// points — the piecewise-linear function with its end values held; the
/// opacity is then corrected for the step, `1 − (1 − a)^step_voxels`.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalyticTf {
    /// Colour and opacity below the first points.
    pub base: [f32; 4],
    /// Colour pieces (one fewer than the colour points).
    pub color: Vec<Piece>,
    /// Opacity pieces (`delta[0]` is the rise of a).
    pub opacity: Vec<Piece>,
    /// The step in voxels the opacity is corrected for.
    pub step_voxels: f32,
}

impl AnalyticTf {
    /// Colour and step-corrected opacity at table coordinate `u` (clamped
    /// to 0…1, as the table's reads are).
    pub fn eval(&self, u: f32) -> [f32; 4] {
        let u = u.clamp(0.0, 1.0);
        let mut e = self.base;
        for p in &self.color {
            let t = ((u - p.x) * p.inv).clamp(0.0, 1.0);
            for (c, d) in e.iter_mut().zip(p.delta) {
                *c += t * d;
            }
        }
        for p in &self.opacity {
            e[3] += ((u - p.x) * p.inv).clamp(0.0, 1.0) * p.delta[0];
        }
        if self.step_voxels != 1.0 {
            e[3] = 1.0 - (1.0 - e[3]).max(0.0).powf(self.step_voxels);
        }
        e
    }
}

/// The pieces of sorted points `(x, value)` in table coordinates.
fn pieces<const N: usize>(pts: &[(f32, [f32; N])]) -> Vec<Piece> {
    pts.windows(2)
        .map(|w| {
            let len = w[1].0 - w[0].0;
            let mut delta = [0.0; 3];
            for (d, (b, a)) in delta.iter_mut().zip(w[1].1.iter().zip(&w[0].1)) {
                *d = b - a;
            }
            Piece { x: w[0].0, inv: if len > 0.0 { 1.0 / len } else { f32::MAX }, delta }
        })
        .collect()
}

impl TransferFunction {
    /// The function in closed form over the value `range` (positions as
    /// table coordinates u), opacity corrected for `step_voxels`; `None`
    /// when it has a 2D function or more than [`MAX_ANALYTIC_POINTS`]
    /// colour or opacity points (then the lookup table serves).
    pub fn analytic(&self, range: (f32, f32), step_voxels: f32) -> Option<AnalyticTf> {
        if self.tf2d.is_some() || self.color.len() > MAX_ANALYTIC_POINTS || self.opacity.len() > MAX_ANALYTIC_POINTS {
            return None;
        }
        let inv_span = 1.0 / (range.1 - range.0).max(1e-20);
        let to_u = |x: f32| match self.units {
            TfUnits::Value => (x - range.0) * inv_span,
            TfUnits::Normalized => x,
        };
        let mut c: Vec<(f32, [f32; 3])> = self.color.iter().map(|p| (to_u(p[0]), [p[1], p[2], p[3]])).collect();
        c.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut o: Vec<(f32, [f32; 1])> = self.opacity.iter().map(|p| (to_u(p[0]), [p[1]])).collect();
        o.sort_by(|a, b| a.0.total_cmp(&b.0));
        Some(AnalyticTf {
            base: [c[0].1[0], c[0].1[1], c[0].1[2], o[0].1[0]],
            color: pieces(&c),
            opacity: pieces(&o),
            step_voxels: step_voxels.max(1e-6),
        })
    }
}

/// Inserts `p` into points sorted by their first value (replacing a point
/// at the same position); returns its index.
fn insert_sorted<const N: usize>(points: &mut Vec<[f32; N]>, p: [f32; N]) -> usize {
    if let Some(i) = points.iter().position(|q| q[0] == p[0]) {
        points[i] = p;
        return i;
    }
    let i = points.partition_point(|q| q[0] < p[0]);
    points.insert(i, p);
    i
}

/// Opacity of a slab `step` voxels thick, given the opacity `a` of a slab one
/// voxel thick: `1 − (1 − a)^step`.
pub fn correct_opacity(a: f32, step: f32) -> f32 {
    1.0 - (1.0 - a.clamp(0.0, 1.0)).powf(step)
}

/// Linear interpolation in a lookup table at normalized position `u` (0…1),
/// matching a linearly filtered texture of `lut.len()` texels addressed at
/// texel centres `(u·(n−1) + 0.5) / n`.
pub fn lut_lookup(lut: &[[f32; 4]], u: f32) -> [f32; 4] {
    let n = lut.len();
    let x = u.clamp(0.0, 1.0) * (n - 1) as f32;
    let i = (x.floor() as usize).min(n - 2);
    let f = x - i as f32;
    let (a, b) = (lut[i], lut[i + 1]);
    [0, 1, 2, 3].map(|k| a[k] + (b[k] - a[k]) * f)
}

fn piecewise<const N: usize>(pts: &[(f32, [f32; N])], x: f32) -> [f32; N] {
    let first = pts[0];
    let last = pts[pts.len() - 1];
    if x <= first.0 {
        return first.1;
    }
    if x >= last.0 {
        return last.1;
    }
    for w in pts.windows(2) {
        let (x0, v0) = w[0];
        let (x1, v1) = w[1];
        if x >= x0 && x <= x1 {
            let t = if x1 > x0 { (x - x0) / (x1 - x0) } else { 1.0 };
            let mut out = v0;
            for k in 0..N {
                out[k] = v0[k] + (v1[k] - v0[k]) * t;
            }
            return out;
        }
    }
    last.1
}

#[cfg(test)]
mod edit_tests {
    use super::*;

    #[test]
    fn points_are_added_moved_and_removed_in_order() {
        let mut tf = TransferFunction::window_ramp(0.0, 100.0);
        assert_eq!(tf.add_opacity_point(50.0, 0.2).unwrap(), 1);
        // Between 50 (0.2) and 100 (1): the function interpolates the new point.
        let at = |tf: &TransferFunction, v: f32| tf.eval(v, (0.0, 100.0))[3];
        assert!((at(&tf, 75.0) - 0.6).abs() < 1e-6, "{}", at(&tf, 75.0));
        // Moving it past the last point keeps the points sorted.
        assert_eq!(tf.move_opacity_point(1, 120.0, 0.5).unwrap(), 2);
        assert!(tf.opacity.windows(2).all(|w| w[0][0] < w[1][0]), "{:?}", tf.opacity);
        // A point at an existing position replaces it.
        assert_eq!(tf.add_opacity_point(0.0, 0.3).unwrap(), 0);
        assert_eq!(tf.opacity.len(), 3);
        assert!((at(&tf, 0.0) - 0.3).abs() < 1e-6);
        tf.remove_opacity_point(2).unwrap();
        assert_eq!(tf.opacity, vec![[0.0, 0.3], [100.0, 1.0]]);
        assert_eq!(tf.add_color_point(50.0, [1.0, 0.0, 0.0]).unwrap(), 1);
        assert_eq!(tf.eval(50.0, (0.0, 100.0))[..3], [1.0, 0.0, 0.0]);
        tf.move_color_point(1, -10.0, [0.0, 1.0, 0.0]).unwrap();
        assert_eq!(tf.color[0], [-10.0, 0.0, 1.0, 0.0]);
        tf.remove_color_point(0).unwrap();
        // Bad edits are errors, and leave the function as it was.
        let before = tf.clone();
        assert!(tf.add_opacity_point(f32::NAN, 0.5).is_err());
        assert!(tf.add_opacity_point(1.0, 1.5).is_err());
        assert!(tf.move_opacity_point(9, 1.0, 0.5).is_err());
        assert!(tf.add_color_point(1.0, [0.0, 2.0, 0.0]).is_err());
        tf.remove_opacity_point(0).unwrap();
        assert!(tf.remove_opacity_point(0).is_err(), "the last opacity point stays");
        tf.opacity = before.opacity.clone();
        assert_eq!(tf, before);
    }

    #[test]
    fn window_level_shifts_and_scales_the_points() {
        let mut tf = TransferFunction::preset("ct-bone").unwrap();
        let before = tf.clone();
        let (w0, c0) = tf.window_level();
        assert_eq!((w0, c0), (3071.0 + 3024.0, 0.5 * (3071.0 - 3024.0)));
        tf.set_window_level(400.0, 40.0).unwrap();
        assert_eq!(tf.window_level(), (400.0, 40.0));
        // The shape is kept: a value at the same relative position has the
        // same colour and opacity as before.
        for u in [0.0f32, 0.13, 0.5, 0.77, 1.0] {
            let old = before.eval(c0 - 0.5 * w0 + u * w0, (0.0, 1.0));
            let new = tf.eval(40.0 - 200.0 + u * 400.0, (0.0, 1.0));
            for k in 0..4 {
                assert!((old[k] - new[k]).abs() < 1e-4, "u {u}: {old:?} vs {new:?}");
            }
        }
        let kept = tf.clone();
        assert!(tf.set_window_level(0.0, 40.0).is_err());
        assert!(tf.set_window_level(f32::NAN, 40.0).is_err());
        assert_eq!(tf, kept);
        // Colour maps span the points, keep the opacity.
        tf.set_colormap("cool-warm").unwrap();
        assert_eq!(tf.opacity, kept.opacity);
        assert_eq!(tf.eval(40.0, (0.0, 1.0))[..3], [0.865, 0.865, 0.865]);
        assert!(tf.set_colormap("rainbow").is_err());
        assert_eq!(TransferFunction::from_json(&tf.to_json()).unwrap(), tf);
    }

    #[test]
    fn gradient_opacity_is_a_table_over_the_magnitude() {
        let mut tf = TransferFunction::preset("ct-bone").unwrap();
        assert_eq!(tf.gradient_table(), None);
        assert_eq!(tf.gradient_opacity_at(1e9), 1.0);
        // Slicer's CT-Bone gradient opacity: 0 at 0, 1 at 2000 HU/mm (shape).
        tf.gradient_opacity = vec![[2000.0, 1.0], [0.0, 0.0]];
        tf.validate().unwrap();
        assert!((tf.gradient_opacity_at(500.0) - 0.25).abs() < 1e-6);
        assert_eq!(tf.gradient_opacity_at(5000.0), 1.0);
        let (table, g_max) = tf.gradient_table().unwrap();
        assert_eq!((table.len(), g_max), (GRADIENT_TABLE_SIZE, 2000.0));
        for (i, &f) in table.iter().enumerate() {
            assert!((f - i as f32 / 255.0).abs() < 1e-5, "{i}: {f}");
        }
        assert_eq!(TransferFunction::from_json(&tf.to_json()).unwrap(), tf);
        tf.gradient_opacity.push([-1.0, 0.5]);
        assert!(tf.validate().is_err());
    }

    #[test]
    fn widgets_are_added_moved_and_removed_and_follow_window_level() {
        use crate::transfer2d::Widget;
        let mut tf = TransferFunction::window_ramp(0.0, 100.0);
        assert!(tf.move_widget(0, 1.0, 0.0).is_err(), "no 2D function yet");
        let tri = Widget::Triangle { value: 50.0, width: 20.0, gradient: [5.0, 40.0], color: [1.0; 3], opacity: 0.5 };
        assert_eq!(tf.add_widget(tri.clone(), 80.0).unwrap(), 0);
        assert_eq!(tf.tf2d.as_ref().unwrap().gradient_max, 80.0);
        let boxed = Widget::Box { value: [0.0, 10.0], gradient: [0.0, 80.0], color: [0.5; 3], opacity: 0.1 };
        assert_eq!(tf.add_widget(boxed, 999.0).unwrap(), 1);
        tf.move_widget(0, 10.0, -10.0).unwrap();
        let at = |tf: &TransferFunction, v: f32, g: f32| tf.tf2d.as_ref().unwrap().eval(v, g, |x| x)[3];
        // The apex moved to 60 and the cut to 0 (gradients stay ≥ 0); the top to 35.
        assert!((at(&tf, 60.0, 35.0) - 0.5).abs() < 1e-6);
        assert_eq!(at(&tf, 50.0, 2.0), 0.0);
        // A bad widget or a gradient opacity beside the 2D function is refused.
        let before = tf.clone();
        let bad = Widget::Gaussian { value: 0.0, gradient: 1.0, sigma: [0.0, 1.0], color: [1.0; 3], opacity: 0.5 };
        assert!(tf.add_widget(bad, 80.0).is_err());
        assert!(tf.move_widget(7, 1.0, 1.0).is_err());
        assert_eq!(tf, before);
        tf.gradient_opacity = vec![[0.0, 1.0]];
        assert!(tf.validate().is_err());
        tf.gradient_opacity.clear();
        // Window/level moves the widgets with the points and scales widths.
        tf.set_window_level(200.0, 100.0).unwrap();
        match &tf.tf2d.as_ref().unwrap().widgets[0] {
            Widget::Triangle { value, width, .. } => {
                assert!((value - 120.0).abs() < 1e-3 && (width - 40.0).abs() < 1e-3)
            }
            w => panic!("{w:?}"),
        }
        assert_eq!(TransferFunction::from_json(&tf.to_json()).unwrap(), tf);
        tf.remove_widget(1).unwrap();
        tf.remove_widget(0).unwrap();
        assert_eq!(tf.tf2d, None, "removing the last widget returns to 1D");
    }

    #[test]
    fn files_round_trip() {
        for name in PRESET_NAMES {
            let mut tf = TransferFunction::preset(name).unwrap();
            tf.add_opacity_point(0.123_456_7, 0.25).unwrap();
            let back = TransferFunction::from_json(&tf.to_json()).unwrap();
            assert_eq!(back, tf, "{name}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses() {
        for name in PRESET_NAMES {
            let tf = TransferFunction::preset(name).unwrap();
            assert_eq!(&tf.name, name);
            assert!(!tf.source.is_empty(), "{name} must say where it comes from");
        }
        assert!(matches!(TransferFunction::preset("nope"), Err(TfError::UnknownPreset(_))));
    }

    #[test]
    fn piecewise_linear_and_clamped() {
        let tf = TransferFunction::window_ramp(0.0, 100.0);
        assert_eq!(tf.eval(-5.0, (0.0, 1.0)), [0.0; 4]);
        assert_eq!(tf.eval(500.0, (0.0, 1.0)), [1.0; 4]);
        let m = tf.eval(25.0, (0.0, 1.0));
        assert!((m[0] - 0.25).abs() < 1e-6 && (m[3] - 0.25).abs() < 1e-6);
    }

    #[test]
    fn opacity_correction_composes() {
        // Two half-voxel slabs must absorb what one voxel absorbs.
        let a = 0.6;
        let h = correct_opacity(a, 0.5);
        let two = 1.0 - (1.0 - h) * (1.0 - h);
        assert!((two - a).abs() < 1e-6);
        assert_eq!(correct_opacity(a, 1.0), a);
    }

    #[test]
    fn the_closed_form_is_the_piecewise_function_the_table_samples() {
        for name in PRESET_NAMES {
            let tf = TransferFunction::preset(name).unwrap();
            let range = (-1024.0, 3071.0);
            let Some(a) = tf.analytic(range, 0.5) else {
                assert!(tf.tf2d.is_some() || tf.color.len() > MAX_ANALYTIC_POINTS, "{name}");
                continue;
            };
            let lut = tf.lut(range, 4096, 0.5);
            for i in 0..=1000 {
                let u = i as f32 / 1000.0 * 1.2 - 0.1;
                let v = range.0 + u.clamp(0.0, 1.0) * (range.1 - range.0);
                let [r, g, b, o] = tf.eval(v, range);
                let want = [r, g, b, correct_opacity(o, 0.5)];
                let got = a.eval(u);
                let table = lut_lookup(&lut, u);
                // The table's entry pair around u (its lerp can miss a kink
                // between them by at most their difference).
                let x = (u.clamp(0.0, 1.0) * (lut.len() - 1) as f32).floor() as usize;
                let (e0, e1) = (lut[x.min(lut.len() - 2)], lut[x.min(lut.len() - 2) + 1]);
                for k in 0..4 {
                    assert!((got[k] - want[k]).abs() < 1e-4, "{name} u {u}: {got:?} vs {want:?}");
                    let bound = (e1[k] - e0[k]).abs() + 1e-4;
                    assert!((got[k] - table[k]).abs() <= bound, "{name} u {u}: {got:?} vs table {table:?}");
                }
            }
        }
        let mut many = TransferFunction::window_ramp(0.0, 1.0);
        for i in 0..MAX_ANALYTIC_POINTS {
            many.add_opacity_point(i as f32 * 0.1 + 0.05, 0.3).unwrap();
        }
        assert_eq!(many.analytic((0.0, 1.0), 1.0), None, "too many points: the table serves");
    }

    #[test]
    fn lut_lookup_hits_entries_and_midpoints() {
        let tf = TransferFunction::window_ramp(0.0, 1.0);
        let lut = tf.lut((0.0, 1.0), 5, 1.0);
        assert_eq!(lut_lookup(&lut, 0.5), lut[2]);
        let mid = lut_lookup(&lut, 0.125);
        assert!((mid[0] - 0.125).abs() < 1e-6);
    }

    #[test]
    fn rejects_bad_json() {
        assert!(matches!(TransferFunction::from_json("{"), Err(TfError::Json(_))));
        let t = r#"{"name":"x","color":[[0,2,0,0]],"opacity":[[0,0]]}"#;
        assert!(matches!(TransferFunction::from_json(t), Err(TfError::BadValue { .. })));
        let t = r#"{"name":"x","color":[],"opacity":[[0,0]]}"#;
        assert!(matches!(TransferFunction::from_json(t), Err(TfError::Empty(_))));
    }

    #[test]
    fn normalized_units_follow_range() {
        let t = r#"{"name":"n","units":"normalized","color":[[0,0,0,0],[1,1,1,1]],"opacity":[[0,0],[1,1]]}"#;
        let tf = TransferFunction::from_json(t).unwrap();
        let v = tf.eval(150.0, (100.0, 200.0));
        assert!((v[3] - 0.5).abs() < 1e-6);
    }
}
