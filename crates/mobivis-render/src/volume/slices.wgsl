// Slice-based volume rendering and the MPR view, appended to the ray
// caster's WGSL (its Params `p`, `sample_tc`, `value_at`, `shade`, `lut_at`,
// `window`; raycast.wgsl). The CPU side (proxy geometry, planes) is
// mobivis_data::slices; the Rust side volume/slices.rs.

struct SliceParams {
    perm: vec4u,       // xyz: the volume-frame axis each texture axis is; w: mode (0 composite, 1 max, 2 min)
    normal: vec4f,     // xyz unit slice normal (volume frame), w spacing between slices (mm)
    mpr_origin: vec4f, // MPR: xyz image centre (volume frame)
    mpr_right: vec4f,  // MPR: xyz one pixel right (mm), w width
    mpr_up: vec4f,     // MPR: xyz one pixel up (mm), w height
};

@group(0) @binding(6) var<uniform> sp: SliceParams;

struct SliceOut {
    @builtin(position) clip: vec4f,
    @location(0) pos: vec3f,
};

// A slice vertex through the ray caster's camera (`project`, raycast.wgsl).
@vertex
fn vs_slice(@location(0) pos: vec3f) -> SliceOut {
    var o: SliceOut;
    o.clip = project(pos);
    o.pos = pos;
    return o;
}

fn to_texture(v: vec3f) -> vec3f {
    return vec3f(v[sp.perm.x], v[sp.perm.y], v[sp.perm.z]);
}

// One slice fragment: the projection modes return the windowed value (the
// blend keeps the maximum or minimum); composite returns premultiplied
// colour with the opacity corrected from the ray caster's step to the
// distance between slices along this pixel's ray.
@fragment
fn fs_slice(i: SliceOut) -> @location(0) vec4f {
    var dir = p.forward.xyz;
    if (p.eye.w < 0.5) {
        dir = normalize(i.pos - p.eye.xyz);
    }
    let q = to_texture(i.pos);
    let v = value_at(q);
    if (sp.perm.w != 0u) {
        return vec4f(vec3f(window(v)), 1.0);
    }
    let e = lut_at(v);
    let ratio = sp.normal.w / max(abs(dot(dir, sp.normal.xyz)), 1e-3) / p.forward.w;
    let a = 1.0 - pow(max(1.0 - e.a, 0.0), ratio);
    var rgb = e.rgb;
    if (p.flags.z != 0u && a > 0.0) {
        rgb = shade(rgb, q, to_texture(dir));
    }
    return vec4f(min(rgb, vec3f(1.0)) * a, a);
}

// The slices' footprint, written white before the minimum-intensity slices.
@fragment
fn fs_box(i: SliceOut) -> @location(0) vec4f {
    return vec4f(1.0);
}

// The MPR view: the windowed value at each pixel's point of the plane,
// black outside the volume.
@fragment
fn fs_mpr(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    let pix = floor(frag.xy);
    let x = pix.x + 0.5 - sp.mpr_right.w * 0.5;
    let y = sp.mpr_up.w * 0.5 - pix.y - 0.5;
    let pos = sp.mpr_origin.xyz + sp.mpr_right.xyz * x + sp.mpr_up.xyz * y;
    if (any(abs(pos) > p.half_extent.xyz + vec3f(1e-4))) {
        return vec4f(0.0, 0.0, 0.0, 1.0);
    }
    return vec4f(vec3f(window(value_at(pos))), 1.0);
}
