// Mesh passes: the vertex stage, the glTF metallic-roughness material, and
// the two fragment entries that use them: `fs_forward` (the forward
// reference: shade and tone map in place) and the deferred geometry pass
// (`fs_store`, generated for the layout's attachments, see
// scene::gbuffer::output_wgsl). Prepended: `const OCT`, `const LAYOUT`,
// pack.wgsl, shade.wgsl.

struct MaterialU {
    base_color: vec4<f32>,
    // rgb emissive factor × strength
    emissive: vec4<f32>,
    // metallic, roughness, normal scale, occlusion strength
    mr: vec4<f32>,
    // x = alpha cutoff (0: opaque), y = 1 with a normal map, z = double sided
    flags: vec4<f32>,
}

@group(1) @binding(0) var<uniform> material: MaterialU;
@group(1) @binding(1) var t_base: texture_2d<f32>;
@group(1) @binding(2) var t_mr: texture_2d<f32>;
@group(1) @binding(3) var t_normal: texture_2d<f32>;
@group(1) @binding(4) var t_occlusion: texture_2d<f32>;
@group(1) @binding(5) var t_emissive: texture_2d<f32>;
@group(1) @binding(6) var t_sampler: sampler;
// The mesh's lightmap (on UV1) and how it is encoded.
@group(1) @binding(7) var t_lightmap: texture_2d<f32>;
// x = 0 none, 1 RGBM, 2 linear (RGB9E5 / float), 3 per-vertex AO in
// uv1.x (no lightmap); y = RGBM range
@group(1) @binding(8) var<uniform> mesh_lightmap: vec4<f32>;

struct VIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv0: vec2<f32>,
    @location(4) uv1: vec2<f32>,
}

struct VOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv0: vec2<f32>,
    @location(4) view_depth: f32,
    @location(5) uv1: vec2<f32>,
}

@vertex
fn vs_mesh(v: VIn) -> VOut {
    var o: VOut;
    o.clip = frame.view_proj * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    o.normal = v.normal;
    o.tangent = v.tangent;
    o.uv0 = v.uv0;
    o.uv1 = v.uv1;
    o.view_depth = -(frame.view * vec4<f32>(v.position, 1.0)).z;
    return o;
}

// The material at a fragment; `front` flips the normal of back faces of
// double-sided materials. Discards cut-out texels (alpha mask).
fn surface_of(v: VOut, front: bool) -> Surface {
    let bc = material.base_color * textureSample(t_base, t_sampler, v.uv0);
    if (material.flags.x > 0.0 && bc.a < material.flags.x) {
        discard;
    }
    let mr = textureSample(t_mr, t_sampler, v.uv0);
    let occ = textureSample(t_occlusion, t_sampler, v.uv0).r;
    let em = textureSample(t_emissive, t_sampler, v.uv0).rgb;
    let tn = textureSample(t_normal, t_sampler, v.uv0).xyz * 2.0 - vec3<f32>(1.0);
    var n = normalize(v.normal);
    if (material.flags.y > 0.5 && dot(v.tangent.xyz, v.tangent.xyz) > 0.0) {
        let t = normalize(v.tangent.xyz - n * dot(n, v.tangent.xyz));
        let b = cross(n, t) * select(-1.0, 1.0, v.tangent.w >= 0.0);
        let m = vec3<f32>(tn.xy * material.mr.z, tn.z);
        n = normalize(t * m.x + b * m.y + n * m.z);
    }
    if (!front && material.flags.z > 0.5) {
        n = -n;
    }
    var s: Surface;
    s.normal = n;
    s.base_color = bc.rgb;
    s.metallic = clamp(material.mr.x * mr.b, 0.0, 1.0);
    s.roughness = clamp(material.mr.y * mr.g, 0.0, 1.0);
    s.occlusion = 1.0 + material.mr.w * (occ - 1.0);
    s.light = material.emissive.rgb * em;
    s.baked = 0.0;
    if (mesh_lightmap.x > 2.5) {
        // Baked per-vertex ambient access: occludes the image-based light.
        s.occlusion *= clamp(v.uv1.x, 0.0, 1.0);
    } else if (mesh_lightmap.x > 0.5) {
        // Static diffuse from the lightmap: irradiance E, reflected as diffuse / π · E.
        let t = textureSample(t_lightmap, t_sampler, v.uv1);
        let e = select(t.rgb * (t.a * mesh_lightmap.y), t.rgb, mesh_lightmap.x > 1.5);
        s.light += s.base_color * (1.0 - s.metallic) / PI * e;
        s.baked = 1.0;
    }
    return s;
}

@fragment
fn fs_forward(v: VOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    let s = surface_of(v, front);
    let view = normalize(frame.camera.xyz - v.world);
    return display(shade(shading_of(s), v.world, view));
}

// What the geometry pass stores, in the layout's struct.
fn stored(v: VOut, front: bool) -> GStored {
    let s = surface_of(v, front);
    return store_layout(s, v.view_depth);
}

// The fullscreen background of the forward path.
@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let uv = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(uv * 2.0 - 1.0, 1.0, 1.0);
}

@fragment
fn fs_background(@builtin(position) p: vec4f) -> @location(0) vec4<f32> {
    return display(background(p.xy));
}

// The counting pass of the bandwidth accounting: every fragment adds one
// (additive blending into a float target).
@fragment
fn fs_count() -> @location(0) vec4<f32> {
    return vec4<f32>(1.0, 0.0, 0.0, 1.0);
}
