//! Camera response recovery (Debevec & Malik 1997): from pixels seen at
//! several known exposures, the log inverse response `g(z) = ln f⁻¹(z)`
//! minimizing
//!
//! `Σᵢ Σⱼ [w(Zᵢⱼ)(g(Zᵢⱼ) − ln Eᵢ − ln tⱼ)]² + λ Σ_z [w(z) g″(z)]²`
//!
//! over the 256 values of `g` and the log radiances `ln Eᵢ`, with
//! `g(128) = 0` fixing the scale and the hat weight
//! `w(z) = min(z, 255 − z) + 1`. The result is returned as a linear table normalized to 1 at code
//! 255 (the white point). With exposures only estimated (no manifest
//! exposures) the problem keeps the exponential ambiguity of Grossberg &
//! Nayar: `g` is then only determined up to a power, fixed here by the
//! exposures the caller estimated.

use nalgebra::{DMatrix, DVector};

/// One scene point seen in several frames: `(code, ln exposure)` pairs.
pub type Observation = Vec<(u8, f32)>;

fn hat(z: usize) -> f64 {
    (z.min(255 - z) + 1) as f64
}

/// Solves for the response from `obs` (points with at least two distinct
/// codes are used) with smoothness `lambda`. Returns 256 increasing linear
/// values (1 at code 255), or `None` when the data do not determine the
/// curve (fewer than 8 usable points or a singular system).
pub fn recover_response(obs: &[Observation], lambda: f32) -> Option<[f32; 256]> {
    let points: Vec<&Observation> =
        obs.iter().filter(|o| o.len() >= 2 && o.iter().any(|&(z, _)| z != o[0].0)).collect();
    if points.len() < 8 {
        return None;
    }
    let n = 256 + points.len();
    // Normal equations AᵀA x = Aᵀb, accumulated row by row.
    let mut ata = DMatrix::<f64>::zeros(n, n);
    let mut atb = DVector::<f64>::zeros(n);
    let mut add_row = |cols: &[(usize, f64)], rhs: f64| {
        for &(i, a) in cols {
            atb[i] += a * rhs;
            for &(j, b) in cols {
                ata[(i, j)] += a * b;
            }
        }
    };
    for (p, o) in points.iter().enumerate() {
        for &(z, ln_t) in o.iter() {
            let w = hat(z as usize);
            add_row(&[(z as usize, w), (256 + p, -w)], w * f64::from(ln_t));
        }
    }
    let l = f64::from(lambda);
    for z in 1..255 {
        let w = l * hat(z);
        add_row(&[(z - 1, w), (z, -2.0 * w), (z + 1, w)], 0.0);
    }
    // g(128) = 0, heavily weighted.
    add_row(&[(128, 1e4)], 0.0);
    let x = ata.cholesky()?.solve(&atb);
    let g: Vec<f64> = (0..256).map(|z| x[z]).collect();
    if g.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // Linear, normalized at the white point, forced strictly increasing.
    let top = g[255];
    let mut out = [0f32; 256];
    let mut last = 0f32;
    for z in 0..256 {
        let v = ((g[z] - top).exp() as f32).max(last + 1e-7);
        out[z] = v;
        last = v;
    }
    let scale = out[255];
    for v in &mut out {
        *v /= scale;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::Rng;
    use mobivis_data::capture::Response;

    /// Brackets of random radiances through a known curve; the recovered
    /// curve matches it (normalized at code 128) within 5 % over codes
    /// 16…240.
    #[test]
    fn recovers_known_curves_from_brackets() {
        for truth in [Response::Filmic, Response::Gamma(1.8), Response::Srgb] {
            let mut rng = Rng::new(7);
            let stops = [-3.0f32, -1.5, 0.0, 1.5, 3.0];
            let obs: Vec<Observation> = (0..300)
                .map(|_| {
                    let e = 2f32.powf(rng.uniform(-6.0, 2.0));
                    stops
                        .iter()
                        .map(|&s| {
                            let t = 2f32.powf(s);
                            let z = (truth.encode(e * t) * 255.0).round() as u8;
                            (z, t.ln())
                        })
                        .collect()
                })
                .collect();
            let table = recover_response(&obs, 20.0).expect("solvable");
            let mid = truth.decode(128.0 / 255.0);
            for z in 16..=240usize {
                let want = truth.decode(z as f32 / 255.0) / mid;
                let got = table[z] / table[128];
                assert!((got / want - 1.0).abs() < 0.05, "{truth:?}: code {z}: {got} vs {want}");
            }
            assert!(table.windows(2).all(|w| w[1] > w[0]));
        }
    }

    #[test]
    fn too_little_data_is_refused() {
        assert!(recover_response(&[vec![(10, 0.0), (20, 1.0)]], 10.0).is_none());
    }
}
