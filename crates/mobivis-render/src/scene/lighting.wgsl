// The deferred lighting pass: one fullscreen triangle reads the G-buffer,
// rebuilds the position from depth, shades (shade.wgsl) and tone maps in
// the same pass, so the light accumulation is never written in full
// float. Prepended: `const OCT`, pack.wgsl, shade.wgsl; appended: the
// G-buffer bindings (group 1) and `fs_lighting`, generated for the layout
// and its depth source (scene::renderer).

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let uv = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(uv * 2.0 - 1.0, 0.0, 1.0);
}

// Linear radiance at a G-buffer pixel.
fn lit(view_pos: vec3<f32>, s: Shading) -> vec3<f32> {
    let world = (frame.inv_view * vec4<f32>(view_pos, 1.0)).xyz;
    let v = normalize(frame.camera.xyz - world);
    return shade(s, world, v);
}

// The output of a lighting pass that leaves tone mapping to a later pass
// (the naive `fat` pipeline): linear HDR into RGBA16F.
fn hdr(c: vec3<f32>) -> vec4<f32> {
    return vec4<f32>(c, 1.0);
}
