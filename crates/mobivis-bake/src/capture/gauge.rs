//! The gauge of a registered scan and the alignments it cannot believe.
//!
//! Registered frames agree with each other but share the first frame's
//! orientation error: the rotation `g_j = q_reported · q_refined⁻¹` is the
//! same for every frame up to the IMU's own noise, which is zero-mean, so
//! their mean is the gauge. A frame whose `g_j` is far from the others' —
//! farther than the IMU's noise plausibly reaches — was aligned wrongly (a
//! repetitive façade matched one window over, a textureless sky that let
//! the fit slide): it is rejected and falls back to its IMU pose, and the
//! gauge is the mean of the rest.
//!
//! The IMU's noise is measured from the scan itself: with per-axis
//! deviation `σ`, the angle `|g_j − g|` follows a Maxwell distribution
//! (three normal axes), whose median is `1.538 σ` and whose 99.9th
//! percentile is `4.03 σ`. So the bound is `4.03 / 1.538 ≈ 2.6` times the
//! median disagreement (of the feature-aligned frames when there are
//! enough, being the most precise), and never under
//! [`MIN_BOUND_DEG`].

use glam::{Quat, Vec4};

/// The smallest disagreement ever rejected, degrees: under it the IMU and
/// the image agree as well as either can be trusted.
pub(super) const MIN_BOUND_DEG: f32 = 0.5;
/// The bound over the median disagreement (the Maxwell distribution's
/// 99.9th percentile over its median).
const BOUND_OVER_MEDIAN: f32 = 4.03 / 1.538;

/// The mean of rotations (as unit quaternions on one hemisphere).
pub(super) fn mean_rotation(qs: impl IntoIterator<Item = Quat>) -> Option<Quat> {
    let mut acc = Vec4::ZERO;
    let mut first: Option<Quat> = None;
    for g in qs {
        let g = match first {
            Some(f) if f.dot(g) < 0.0 => -g,
            None => {
                first = Some(g);
                g
            }
            _ => g,
        };
        acc += Vec4::from(g);
    }
    (acc.length() > 0.0).then(|| Quat::from_vec4(acc).normalize())
}

/// What [`check`] found.
#[derive(Debug, Clone)]
pub(super) struct Verdict {
    /// The gauge: the mean `q_reported · q_refined⁻¹` of the kept frames.
    pub gauge: Quat,
    /// The frames rejected: index, disagreement with the gauge and the
    /// bound it broke, degrees.
    pub rejected: Vec<(usize, f32, f32)>,
}

/// The gauge of the frames `members` (reported and refined orientations
/// per frame; `precise[j]`: aligned by features), rejecting those whose
/// disagreement with it is implausible for the IMU. `None` with fewer than
/// three members (too few to tell the noise from an error).
pub(super) fn check(reported: &[Quat], refined: &[Quat], members: &[usize], precise: &[bool]) -> Option<Verdict> {
    let g = |j: usize| (reported[j] * refined[j].inverse()).normalize();
    if members.len() < 3 {
        let gauge = mean_rotation(members.iter().map(|&j| g(j)))?;
        return Some(Verdict { gauge, rejected: Vec::new() });
    }
    let mut kept: Vec<usize> = members.to_vec();
    let mut rejected = Vec::new();
    for _ in 0..4 {
        let gauge = mean_rotation(kept.iter().map(|&j| g(j)))?;
        let angle = |j: usize| mobivis_data::capture::orientation_error_deg(g(j), gauge);
        let precise_ones: Vec<usize> = kept.iter().copied().filter(|&j| precise[j]).collect();
        let basis = if precise_ones.len() >= 5 { &precise_ones } else { &kept };
        let mut d: Vec<f32> = basis.iter().map(|&j| angle(j)).collect();
        let median = super::exposure::median(&mut d)?;
        let bound = (BOUND_OVER_MEDIAN * median).max(MIN_BOUND_DEG);
        let (ok, bad): (Vec<usize>, Vec<usize>) = kept.iter().partition(|&&j| angle(j) <= bound);
        if bad.is_empty() || ok.len() < 3 {
            return Some(Verdict { gauge, rejected });
        }
        rejected.extend(bad.iter().map(|&j| (j, angle(j), bound)));
        kept = ok;
    }
    let gauge = mean_rotation(kept.iter().map(|&j| g(j)))?;
    Some(Verdict { gauge, rejected })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::Rng;
    use glam::Vec3;

    /// 40 frames with 2° of IMU noise, refined exactly but for a shared
    /// offset; two misaligned by 6°: the gauge is the offset (to the
    /// noise's σ/√N) and exactly those two are rejected.
    #[test]
    fn rejects_what_the_imu_cannot_explain() {
        let mut rng = Rng::new(7);
        let offset = Quat::from_scaled_axis(Vec3::new(0.01, -0.02, 0.015));
        let s = 2f32.to_radians() / 3f32.sqrt();
        let truth: Vec<Quat> = (0..40).map(|i| Quat::from_rotation_y(i as f32 * 0.3)).collect();
        let reported: Vec<Quat> = truth
            .iter()
            .map(|t| *t * Quat::from_scaled_axis(Vec3::new(rng.normal(), rng.normal(), rng.normal()) * s))
            .collect();
        let mut refined: Vec<Quat> = truth.iter().map(|t| offset.inverse() * *t).collect();
        for j in [11, 29] {
            refined[j] *= Quat::from_rotation_x(6f32.to_radians());
        }
        let members: Vec<usize> = (0..40).collect();
        let v = check(&reported, &refined, &members, &[true; 40]).unwrap();
        let mut bad: Vec<usize> = v.rejected.iter().map(|r| r.0).collect();
        bad.sort();
        assert_eq!(bad, vec![11, 29], "{:?}", v.rejected);
        // The remaining error of the gauge: the IMU's noise over √38.
        let err = mobivis_data::capture::orientation_error_deg(v.gauge, offset);
        assert!(err < 0.6, "gauge off by {err}°");
    }
}
