//! The embedding example runs: a host program's own device, encoder and
//! Bgra8Unorm texture draw the ray cast, which matches the CPU reference.

#[path = "../examples/embed.rs"]
mod embed;

#[test]
fn a_host_program_draws_the_volume_into_its_own_bgra_texture() {
    let Some(d) = embed::host_program(128).unwrap() else {
        if std::env::var("MOBIVIS_REQUIRE_GPU").is_ok_and(|v| v == "1") {
            panic!("MOBIVIS_REQUIRE_GPU=1 but the host program found no adapter");
        }
        eprintln!("skipped: no GPU");
        return;
    };
    // The host's texture is BGRA: swapped to RGBA it is the ray cast.
    let rgba: Vec<u8> = d.bgra.chunks(4).flat_map(|p| [p[2], p[1], p[0], p[3]]).collect();
    let reference = mobivis_bake::raycast::render(&d.volume, &d.settings);
    let db = mobivis_bake::metrics::psnr_rgb8(&rgba, &reference);
    // Unswapped, red and blue trade places: the format was honoured.
    let raw = mobivis_bake::metrics::psnr_rgb8(&d.bgra, &reference);
    println!("host Bgra8Unorm frame vs the CPU reference: {db:.1} dB (read as RGBA: {raw:.1} dB)");
    // Measured 77.2 dB on lavapipe and llvmpipe (as the ray caster's own
    // GPU-vs-CPU tests: the same shader, another target format).
    assert!(db >= 70.0, "{db:.1} dB");
    assert!(raw < db - 10.0, "the channels were not swapped: {raw:.1} vs {db:.1} dB");
}
