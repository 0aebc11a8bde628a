//! 2D transfer functions (value × gradient magnitude): the GPU against the
//! CPU reference (3D texture and mosaic, shaded and not), a 2D function
//! blind to the gradient against the 1D function it equals, and empty-space
//! skipping under a 2D function (max difference ≤ 2/255, fewer samples).

use mobivis_bake::metrics::{max_diff_rgb8, psnr_rgb8};
use mobivis_bake::raycast::{Skip, render_skipping};
use mobivis_data::bricks::{BRICK, BrickGrid};
use mobivis_data::transfer2d::{Tf2d, Widget};
use mobivis_data::{RaycastSettings, RenderMode, TransferFunction, Volume, synthetic};
use mobivis_gpu::test_gpu;
use mobivis_render::volume::SkipTexture;
use mobivis_render::{VolumeRaycaster, VolumeTexture};

#[path = "support/settings.rs"]
mod settings;
use settings::{Extra, gpu_frame, orbit_camera, paths, settings};

fn cpu_frame(vol: &Volume, s: &RaycastSettings) -> Vec<u8> {
    render_skipping(vol, s, vol.range(), None).0
}

/// The largest central-difference gradient magnitude a volume of this
/// value range and spacing can have along one axis (value per mm).
fn gradient_scale(vol: &Volume) -> f32 {
    let (lo, hi) = vol.range();
    (hi - lo) / vol.spacing().min_element()
}

/// Boundaries of the Shepp–Logan ellipsoids (a Kniss triangle over the
/// arches between the skull's and the brain's values) and a Gaussian on the
/// bright flat interiors, in normalized value units.
fn boundary_function(vol: &Volume) -> Tf2d {
    let g = gradient_scale(vol);
    Tf2d {
        gradient_max: 0.5 * g,
        widgets: vec![
            Widget::Triangle {
                value: 0.5,
                width: 0.9,
                gradient: [0.02 * g, 0.5 * g],
                color: [0.95, 0.85, 0.6],
                opacity: 0.7,
            },
            Widget::Gaussian {
                value: 0.3,
                gradient: 0.0,
                sigma: [0.05, 0.01 * g],
                color: [0.2, 0.5, 1.0],
                opacity: 0.3,
            },
        ],
    }
}

#[test]
fn a_2d_function_matches_the_cpu_reference_on_the_gpu() {
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = synthetic::shepp_logan(40);
    for (az, el, ortho) in [(30.0, 15.0, false), (110.0, -35.0, true)] {
        let cam = orbit_camera(&vol, az, el, 1.0, ortho);
        for shade in [false, true] {
            let mut s = settings(&vol, RenderMode::Composite, cam, 64, true);
            s.tf.shade = shade;
            let plain = cpu_frame(&vol, &s);
            s.tf.tf2d = Some(boundary_function(&vol));
            s.tf.validate().unwrap();
            let cpu = cpu_frame(&vol, &s);
            // The 2D function shows something else than the 1D one.
            let changed = psnr_rgb8(&cpu, &plain);
            assert!(changed < 25.0, "shade {shade}: the 2D function's image is the 1D one's ({changed:.1} dB)");
            assert!(cpu.chunks(4).filter(|p| p[0] > 20).count() > 200, "the test image needs content");
            for path in paths(&gpu) {
                let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
                let got = gpu_frame(&gpu, &c, &tex, &s, Extra::default());
                let psnr = psnr_rgb8(&got, &cpu);
                eprintln!("tf2d az {az} shade {shade} {path:?}: GPU vs CPU {psnr:.1} dB");
                assert!(psnr >= 35.0, "az {az} shade {shade} {path:?}: GPU vs CPU {psnr:.1} dB");
            }
        }
    }
}

#[test]
fn a_gradient_blind_2d_function_renders_as_its_1d_function() {
    // Boxes over every gradient magnitude, each over a value range with its
    // own colour and opacity: the 1D function with the same steps (points
    // doubled at each edge) draws the same image, on the CPU and the GPU.
    let vol = synthetic::shepp_logan(40);
    let cam = orbit_camera(&vol, 40.0, 20.0, 1.0, false);
    let mut s = settings(&vol, RenderMode::Composite, cam, 64, false);
    s.tf.shade = false;
    let steps =
        [(0.0f32, 0.25f32, [0.1f32, 0.2, 0.9], 0.02f32), (0.25, 0.6, [0.9, 0.4, 0.2], 0.1), (0.6, 1.0, [1.0; 3], 0.4)];
    let eps = 1e-4;
    let mut one_d = s.tf.clone();
    one_d.color = steps.iter().flat_map(|&(a, b, c, _)| [[a, c[0], c[1], c[2]], [b - eps, c[0], c[1], c[2]]]).collect();
    one_d.opacity = steps.iter().flat_map(|&(a, b, _, o)| [[a, o], [b - eps, o]]).collect();
    let g = 10.0 * gradient_scale(&vol);
    let boxes = steps
        .iter()
        .map(|&(a, b, color, opacity)| Widget::Box { value: [a, b - eps], gradient: [0.0, g], color, opacity })
        .collect();
    let mut two_d = s.tf.clone();
    two_d.tf2d = Some(Tf2d { gradient_max: g, widgets: boxes });
    two_d.validate().unwrap();
    // Both tables step between neighbouring entries at the edges: the 1D
    // table has 1024 entries, the 2D 512, so a few pixels near a value edge
    // may differ; the rest must agree.
    let (s1, s2) = (RaycastSettings { tf: one_d, ..s.clone() }, RaycastSettings { tf: two_d, ..s.clone() });
    let (a, b) = (cpu_frame(&vol, &s1), cpu_frame(&vol, &s2));
    let psnr = psnr_rgb8(&a, &b);
    eprintln!("gradient-blind 2D vs 1D (CPU): {psnr:.1} dB");
    assert!(psnr >= 35.0, "a gradient-blind 2D function differs from its 1D function: {psnr:.1} dB");
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    for path in paths(&gpu) {
        let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
        let got = gpu_frame(&gpu, &c, &tex, &s2, Extra::default());
        let p = psnr_rgb8(&got, &b);
        assert!(p >= 35.0, "{path:?}: gradient-blind 2D GPU vs CPU {p:.1} dB");
    }
}

#[test]
fn skipping_under_a_2d_function_keeps_the_image() {
    let Some(gpu) = test_gpu() else { return };
    let c = VolumeRaycaster::new(&gpu).unwrap();
    let vol = synthetic::sphere(40, 0.45, 220, 0);
    let cam = orbit_camera(&vol, 35.0, 20.0, 1.0, false);
    let mut s = settings(&vol, RenderMode::Composite, cam, 64, true);
    // A triangle over the ball's boundary (values 100…200 at the top),
    // nothing at the background's value 0: empty bricks outside the ball.
    let g = gradient_scale(&vol);
    s.tf = TransferFunction::window_ramp(0.0, 255.0);
    s.tf.tf2d = Some(Tf2d {
        gradient_max: 0.6 * g,
        widgets: vec![Widget::Triangle {
            value: 150.0,
            width: 100.0,
            gradient: [0.01 * g, 0.6 * g],
            color: [0.9, 0.8, 0.7],
            opacity: 0.8,
        }],
    });
    s.tf.validate().unwrap();
    let grid = BrickGrid::build(&vol, BRICK);
    let (cpu, _) = render_skipping(&vol, &s, vol.range(), None);
    assert!(cpu.chunks(4).filter(|p| p[0] > 20).count() > 100, "the test image needs content");
    for path in paths(&gpu) {
        let tex = VolumeTexture::upload_path(&gpu, &vol, path).unwrap();
        let margin = (tex.range.1 - tex.range.0) / (1u64 << tex.encoding.bits.min(16)) as f32;
        let occ = grid.occupancy(&s, tex.range, margin).unwrap();
        let empty = occ.iter().filter(|&&o| o == 0).count();
        assert!(empty * 4 > occ.len(), "only {empty} of {} bricks empty", occ.len());
        let skip = SkipTexture::new(&gpu, &grid, &occ).unwrap();
        let with = gpu_frame(&gpu, &c, &tex, &s, Extra { skip: Some(&skip), ..Default::default() });
        let without = gpu_frame(&gpu, &c, &tex, &s, Extra::default());
        let m = max_diff_rgb8(&with, &without);
        assert!(m <= 2, "{path:?}: skipping under a 2D function changed the image by {m}/255");
        let (cw, nw) = render_skipping(&vol, &s, vol.range(), Some(Skip { grid: &grid, occupancy: &occ }));
        let (co, no) = render_skipping(&vol, &s, vol.range(), None);
        assert!(max_diff_rgb8(&cw, &co) <= 2 && nw * 2 < no, "CPU twin: {nw} of {no} samples");
        eprintln!("tf2d skipping {path:?}: max diff {m}, CPU samples {nw} of {no}");
    }
}
