// Shading shared by the forward reference and the deferred lighting pass:
// image-based light (SH9 diffuse, GGX prefiltered specular + DFG table),
// directional lights (GGX, height-correlated Smith, Schlick Fresnel),
// tone mapping (ACES fitted, Khronos PBR Neutral) and the sRGB encoding of
// the output. Prepended: pack.wgsl (for `Shading`).

const PI: f32 = 3.14159265358979;
const MAX_LIGHTS: u32 = 4u;

struct Frame {
    view_proj: mat4x4<f32>,
    view: mat4x4<f32>,
    inv_view: mat4x4<f32>,
    inv_proj: mat4x4<f32>,
    // xyz camera position, w = exposure (linear scale)
    camera: vec4<f32>,
    // x, y = viewport size; z = tan(fov_y / 2); w = aspect
    viewport: vec4<f32>,
    // x = GGX mip count, y = tone mapper (0 ACES, 1 PBR Neutral, 2 none), z = 1 when an environment is bound
    params: vec4<f32>,
    // irradiance SH9 (already multiplied by the band factors A_l), rgb
    sh: array<vec4<f32>, 9>,
    // directional lights: direction towards the light, w = 0; point lights:
    // position, w = 1. Colours (irradiance at normal incidence, or intensity
    // for points: irradiance at distance 1) in the next array, w = a point
    // light's radius.
    light_dir: array<vec4<f32>, 4>,
    light_color: array<vec4<f32>, 4>,
    // The local cubemap of shadows: box min (w = 1 when bound), box max
    // (w = face size at mip 0), capture point (w = mip count).
    shadow_min: vec4<f32>,
    shadow_max: vec4<f32>,
    shadow_capture: vec4<f32>,
    // The shadow map of one point light (scene::shadow_map): world → light
    // clip; x = filter (0 none, 1 PCF, 2 PCSS), y = size, z = PCF kernel
    // side or PCSS filter taps, w = PCSS blocker taps; x = near, y = far,
    // z = tan(fov / 2), w = the light's radius; x = the first point
    // light's slot (−1: none), y = 1: output that light's visibility,
    // z = 1: local-corrected reflections from the local cubemap.
    shadow_vp: mat4x4<f32>,
    shadow_map: vec4<f32>,
    shadow_map_light: vec4<f32>,
    shadow_map_slot: vec4<f32>,
}

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var env_ggx: texture_cube<f32>;
@group(0) @binding(2) var env_dfg: texture_2d<f32>;
@group(0) @binding(3) var env_sampler: sampler;
@group(0) @binding(4) var shadow_cube: texture_cube<f32>;
// The shadow map, for comparisons and (as float) for PCSS's blocker search.
@group(0) @binding(5) var shadow_depth: texture_depth_2d;
@group(0) @binding(6) var shadow_depth_raw: texture_2d<f32>;
@group(0) @binding(7) var shadow_cmp: sampler_comparison;
// The local cubemap's opacity alone (R8): what its shadows fetch.
@group(0) @binding(8) var shadow_opacity: texture_cube<f32>;

fn sh_irradiance(n: vec3<f32>) -> vec3<f32> {
    let x = n.x;
    let y = n.y;
    let z = n.z;
    var e = frame.sh[0].rgb * 0.282095;
    e += frame.sh[1].rgb * (0.488603 * y);
    e += frame.sh[2].rgb * (0.488603 * z);
    e += frame.sh[3].rgb * (0.488603 * x);
    e += frame.sh[4].rgb * (1.092548 * x * y);
    e += frame.sh[5].rgb * (1.092548 * y * z);
    e += frame.sh[6].rgb * (0.315392 * (3.0 * z * z - 1.0));
    e += frame.sh[7].rgb * (1.092548 * x * z);
    e += frame.sh[8].rgb * (0.546274 * (x * x - y * y));
    return max(e, vec3<f32>(0.0));
}

fn d_ggx(noh: f32, a: f32) -> f32 {
    let a2 = a * a;
    let f = (noh * a2 - noh) * noh + 1.0;
    return a2 / (PI * f * f);
}

fn v_smith_correlated(nov: f32, nol: f32, a: f32) -> f32 {
    let a2 = a * a;
    let gv = nol * sqrt(nov * nov * (1.0 - a2) + a2);
    let gl = nov * sqrt(nol * nol * (1.0 - a2) + a2);
    return 0.5 / max(gv + gl, 1e-7);
}

fn f_schlick(f0: vec3<f32>, voh: f32) -> vec3<f32> {
    let f = pow(1.0 - voh, 5.0);
    return f0 + (vec3<f32>(1.0) - f0) * f;
}

// Where the ray from `p` along unit `l` leaves the local cubemap's box
// (mobivis_data::local_cubemap::box_exit); −1 where it never does.
fn local_box_exit(p: vec3<f32>, l: vec3<f32>) -> f32 {
    let far = select(frame.shadow_min.xyz, frame.shadow_max.xyz, l > vec3<f32>(0.0));
    let flat_axis = abs(l) <= vec3<f32>(1e-12);
    let t3 = select((far - p) / select(l, vec3<f32>(1.0), flat_axis), vec3<f32>(3e38), flat_axis);
    let t = min(t3.x, min(t3.y, t3.z));
    return select(t, -1.0, t < 0.0 || t > 1e38);
}

// Visibility of a spherical light at `light` of `radius` from `p` through
// the static local cubemap (mobivis_data::local_cubemap, its CPU twin): the
// ray towards the light leaves the box at H; one fetch of 1 − alpha along
// H − capture at the mip whose bilinear footprint spans the light's disc
// projected onto the occluder. 1 outside the box.
fn local_shadow(p: vec3<f32>, light: vec3<f32>, radius: f32) -> f32 {
    let to = light - p;
    let dist2 = dot(to, to);
    if (dist2 <= 0.0) {
        return 1.0;
    }
    let inv_dist = inverseSqrt(dist2);
    let t_hit = local_box_exit(p, to * inv_dist);
    if (t_hit < 0.0) {
        return 1.0;
    }
    let dir = p + t_hit * inv_dist * to - frame.shadow_capture.xyz;
    // r / (θ_texel·|dir|) with r = t_hit·R/|L − p| and θ_texel = 2/size ·
    // (m/|dir|)², m the largest |component|: r·|dir|·size / (2·m²).
    let a = abs(dir);
    let m = max(max(a.x, a.y), max(a.z, 1e-6));
    let ratio = t_hit * radius * inv_dist * length(dir) * frame.shadow_max.w / (2.0 * m * m);
    let lod = clamp(log2(max(ratio, 1.0)), 0.0, frame.shadow_capture.w - 1.0);
    return 1.0 - textureSampleLevel(shadow_opacity, env_sampler, dir, lod).r;
}

// Point k of n of a Vogel (golden-angle) spiral filling the unit disc evenly.
fn vogel(k: u32, n: u32) -> vec2<f32> {
    let r = sqrt((f32(k) + 0.5) / f32(n));
    let a = f32(k) * 2.3999632;
    return r * vec2<f32>(cos(a), sin(a));
}

// Distance along the light's axis of a stored depth (right-handed, depth in [0, 1]).
fn shadow_linear(d: f32) -> f32 {
    let n = frame.shadow_map_light.x;
    let f = frame.shadow_map_light.y;
    return n * f / (f - d * (f - n));
}

// Visibility of the shadow map's light from `p` (normal `nrm`): PCF over a
// k × k grid of bilinear comparisons one texel apart, or PCSS: the mean
// blocker depth z_b over the region the light's disc is seen through, then
// comparisons over a disc of the penumbra's radius R·(z_r − z_b)/(z_r·z_b)
// (in units of the map at depth 1). 1 outside the frustum.
fn map_shadow(p: vec3<f32>, nrm: vec3<f32>) -> f32 {
    let size = frame.shadow_map.y;
    let tan_half = frame.shadow_map_light.z;
    // Normal offset: 1.5 texels at the receiver's distance, against acne.
    let z0 = (frame.shadow_vp * vec4<f32>(p, 1.0)).w;
    let q = p + nrm * (3.0 * z0 * tan_half / size);
    let c = frame.shadow_vp * vec4<f32>(q, 1.0);
    if (c.w <= 0.0) {
        return 1.0;
    }
    // Receivers beyond the far plane (the frustum holds the casters, not
    // every receiver) compare at depth 1: any caster in front shadows them.
    let ndc = vec3<f32>(c.xy / c.w, min(c.z / c.w, 1.0));
    let uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    if (any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0))) {
        return 1.0;
    }
    let texel = 1.0 / size;
    // Receiver-plane depth: on the receiver's plane the stored depth is
    // affine in the map's coordinates, so each tap compares with the
    // plane's own depth there (no self-shadowing of wide kernels on
    // surfaces oblique to the light). The gradient from two points of the
    // plane, clamped at grazing angles.
    let t1 = normalize(cross(nrm, select(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), abs(nrm.x) > 0.7)));
    let t2 = cross(nrm, t1);
    let step = 0.05 * z0 * tan_half;
    let a1 = frame.shadow_vp * vec4<f32>(q + step * t1, 1.0);
    let a2 = frame.shadow_vp * vec4<f32>(q + step * t2, 1.0);
    let e1 = a1.xyz / a1.w - c.xyz / c.w;
    let e2 = a2.xyz / a2.w - c.xyz / c.w;
    // In uv (x as ndc, y flipped): g · duv1 = dz1 and g · duv2 = dz2.
    let u1 = vec2<f32>(0.5 * e1.x, -0.5 * e1.y);
    let u2 = vec2<f32>(0.5 * e2.x, -0.5 * e2.y);
    let det = u1.x * u2.y - u1.y * u2.x;
    var grad = vec2<f32>(0.0);
    if (abs(det) > 1e-12) {
        grad = vec2<f32>(e1.z * u2.y - e2.z * u1.y, u1.x * e2.z - u2.x * e1.z) / det;
        let g = length(grad);
        let g_max = 0.05 / texel * abs(ndc.z - 1.0) + 1e-6;
        grad = grad * min(1.0, g_max / max(g, 1e-12));
    }
    if (frame.shadow_map.x < 1.5) {
        let k = i32(frame.shadow_map.z);
        let h = (k - 1) / 2;
        var sum = 0.0;
        for (var y = -h; y <= h; y = y + 1) {
            for (var x = -h; x <= h; x = x + 1) {
                let o = vec2<f32>(f32(x), f32(y)) * texel;
                sum += textureSampleCompareLevel(shadow_depth, shadow_cmp, uv + o, min(ndc.z + dot(grad, o), 1.0));
            }
        }
        return sum / f32(k * k);
    }
    // PCSS. The light's radius in map units at depth 1 (the map spans
    // 2·z·tan_half at depth z).
    let z_r = c.w;
    let n = frame.shadow_map_light.x;
    let lsu = frame.shadow_map_light.w / (2.0 * tan_half);
    let search = clamp(lsu * (z_r - n) / (z_r * n), texel, 0.25);
    // Each receiver turns the spiral by its own angle (a hash of its
    // position): noise instead of the bands of one fixed pattern.
    let h = fract(sin(dot(floor(p * 512.0), vec3<f32>(12.9898, 78.233, 37.719))) * 43758.5453);
    let rot = mat2x2<f32>(vec2<f32>(cos(6.2831853 * h), sin(6.2831853 * h)), vec2<f32>(-sin(6.2831853 * h), cos(6.2831853 * h)));
    let nb = u32(frame.shadow_map.w);
    let last = vec2<i32>(i32(size) - 1);
    var blockers = 0.0;
    var z_sum = 0.0;
    for (var k = 0u; k < nb; k = k + 1u) {
        let o = search * (rot * vogel(k, nb));
        let t = clamp(vec2<i32>((uv + o) * size), vec2<i32>(0), last);
        let d = textureLoad(shadow_depth_raw, t, 0).r;
        if (d < min(ndc.z + dot(grad, o), 1.0)) {
            blockers += 1.0;
            z_sum += shadow_linear(d);
        }
    }
    if (blockers < 0.5) {
        return 1.0;
    }
    let z_b = z_sum / blockers;
    let radius = clamp(lsu * max(z_r - z_b, 0.0) / (z_r * z_b), texel, 0.25);
    let nf = u32(frame.shadow_map.z);
    var sum = 0.0;
    for (var k = 0u; k < nf; k = k + 1u) {
        let o = radius * (rot * vogel(k, nf));
        sum += textureSampleCompareLevel(shadow_depth, shadow_cmp, uv + o, min(ndc.z + dot(grad, o), 1.0));
    }
    return sum / f32(nf);
}

// Linear HDR radiance leaving the surface at `p` (world) towards `v` (unit, world).
fn shade(s: Shading, p: vec3<f32>, v: vec3<f32>) -> vec3<f32> {
    let n = s.normal;
    let nov = clamp(dot(n, v), 1e-4, 1.0);
    let roughness = clamp(s.roughness, 0.03, 1.0);
    let a = roughness * roughness;
    var color = s.light;
    var visibility = 1.0;
    // Baked surfaces have their diffuse light (sky and key light, with
    // occlusion and shadows) in `s.light` already: only specular is added.
    let diffuse = select(s.diffuse, vec3<f32>(0.0), s.baked > 0.5);
    // Local-corrected reflections (Lopez Mendez 2014): the static
    // environment from the local cubemap along the box-corrected reflected
    // ray, the far environment through its openings.
    let reflections = frame.shadow_min.w > 0.5 && frame.shadow_map_slot.z > 0.5;
    if (frame.params.z > 0.5 || reflections) {
        let r = reflect(-v, n);
        var pre = vec3<f32>(0.0);
        if (frame.params.z > 0.5) {
            let e = sh_irradiance(n);
            color += diffuse * e / PI * s.occlusion;
            let lod = roughness * (frame.params.x - 1.0);
            pre = textureSampleLevel(env_ggx, env_sampler, r, lod).rgb;
        }
        if (reflections) {
            let t = local_box_exit(p, r);
            if (t >= 0.0) {
                let dir = p + t * r - frame.shadow_capture.xyz;
                let lod = roughness * (frame.shadow_capture.w - 1.0);
                let local = textureSampleLevel(shadow_cube, env_sampler, dir, lod);
                pre = local.rgb + (1.0 - local.a) * pre;
            }
        }
        let dfg = textureSampleLevel(env_dfg, env_sampler, vec2<f32>(nov, roughness), 0.0).rg;
        color += pre * (s.f0 * dfg.x + vec3<f32>(dfg.y)) * s.occlusion;
    }
    for (var i = 0u; i < MAX_LIGHTS; i = i + 1u) {
        var lc = frame.light_color[i].rgb;
        if (dot(lc, lc) <= 0.0) {
            continue;
        }
        var l = normalize(frame.light_dir[i].xyz);
        let point = frame.light_dir[i].w > 0.5;
        if (point) {
            let d = frame.light_dir[i].xyz - p;
            lc = lc / max(dot(d, d), 1e-8);
            l = normalize(d);
        }
        let nol = dot(n, l);
        if (nol <= 0.0) {
            continue;
        }
        if (point) {
            var v = 1.0;
            if (frame.shadow_min.w > 0.5) {
                v = local_shadow(p, frame.light_dir[i].xyz, frame.light_color[i].w);
            }
            let first = f32(i) == frame.shadow_map_slot.x;
            if (frame.shadow_map.x > 0.5 && first) {
                v = v * map_shadow(p, n);
            }
            if (first) {
                visibility = v;
            }
            lc = lc * v;
        }
        let h = normalize(v + l);
        let noh = clamp(dot(n, h), 0.0, 1.0);
        let voh = clamp(dot(v, h), 0.0, 1.0);
        let f = f_schlick(s.f0, voh);
        let spec = d_ggx(noh, a) * v_smith_correlated(nov, nol, a) * f;
        // Baked surfaces have the directional (key) lights in their lightmap;
        // point lights stay dynamic.
        let kd = select(diffuse, s.diffuse, point);
        color += (kd / PI + spec) * lc * nol;
    }
    if (frame.shadow_map_slot.y > 0.5) {
        return vec3<f32>(visibility);
    }
    return color;
}

// ACES filmic fit (Stephen Hill's RRT + ODT fit, sRGB primaries).
fn tonemap_aces(c: vec3<f32>) -> vec3<f32> {
    let m_in = mat3x3<f32>(
        vec3<f32>(0.59719, 0.07600, 0.02840),
        vec3<f32>(0.35458, 0.90834, 0.13383),
        vec3<f32>(0.04823, 0.01566, 0.83777),
    );
    let m_out = mat3x3<f32>(
        vec3<f32>(1.60475, -0.10208, -0.00327),
        vec3<f32>(-0.53108, 1.10813, -0.07276),
        vec3<f32>(-0.07367, -0.00605, 1.07602),
    );
    let v = m_in * c;
    let a = v * (v + vec3<f32>(0.0245786)) - vec3<f32>(0.000090537);
    let b = v * (0.983729 * v + vec3<f32>(0.4329510)) + vec3<f32>(0.238081);
    return clamp(m_out * (a / b), vec3<f32>(0.0), vec3<f32>(1.0));
}

// Khronos PBR Neutral tone mapper (2024).
fn tonemap_neutral(c0: vec3<f32>) -> vec3<f32> {
    let start = 0.8 - 0.04;
    let desat = 0.15;
    let x = min(c0.r, min(c0.g, c0.b));
    let offset = select(0.04, x - 6.25 * x * x, x < 0.08);
    var c = c0 - vec3<f32>(offset);
    let peak = max(c.r, max(c.g, c.b));
    if (peak < start) {
        return clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
    }
    let d = 1.0 - start;
    let new_peak = 1.0 - d * d / (peak + d - start);
    c = c * (new_peak / peak);
    let g = 1.0 - 1.0 / (desat * (peak - new_peak) + 1.0);
    return clamp(mix(c, vec3<f32>(new_peak), g), vec3<f32>(0.0), vec3<f32>(1.0));
}

fn linear_to_srgb3(c: vec3<f32>) -> vec3<f32> {
    let lo = c * 12.92;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - vec3<f32>(0.055);
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

// Exposure, tone mapping and the sRGB encoding of the 8-bit output.
fn display(c: vec3<f32>) -> vec4<f32> {
    let x = max(c * frame.camera.w, vec3<f32>(0.0));
    var t = x;
    if (frame.params.y < 0.5) {
        t = tonemap_aces(x);
    } else if (frame.params.y < 1.5) {
        t = tonemap_neutral(x);
    }
    return vec4<f32>(linear_to_srgb3(clamp(t, vec3<f32>(0.0), vec3<f32>(1.0))), 1.0);
}

// World direction of the view ray through pixel `p` (framebuffer coordinates).
fn view_ray_world(p: vec2<f32>) -> vec3<f32> {
    let ndc = vec2<f32>(p.x / frame.viewport.x * 2.0 - 1.0, 1.0 - p.y / frame.viewport.y * 2.0);
    let dir_view = vec3<f32>(ndc.x * frame.viewport.z * frame.viewport.w, ndc.y * frame.viewport.z, -1.0);
    return normalize((frame.inv_view * vec4<f32>(dir_view, 0.0)).xyz);
}

// View-space position from the linear depth (distance along −z): the view
// ray through the pixel scaled by similar triangles.
fn view_pos_linear(p: vec2<f32>, depth: f32) -> vec3<f32> {
    let ndc = vec2<f32>(p.x / frame.viewport.x * 2.0 - 1.0, 1.0 - p.y / frame.viewport.y * 2.0);
    return vec3<f32>(ndc.x * frame.viewport.z * frame.viewport.w, ndc.y * frame.viewport.z, -1.0) * depth;
}

// View-space position from a hardware depth value through the inverse projection.
fn view_pos_hw(p: vec2<f32>, d: f32) -> vec3<f32> {
    let ndc = vec2<f32>(p.x / frame.viewport.x * 2.0 - 1.0, 1.0 - p.y / frame.viewport.y * 2.0);
    let h = frame.inv_proj * vec4<f32>(ndc, d, 1.0);
    return h.xyz / h.w;
}

fn background(p: vec2<f32>) -> vec3<f32> {
    // params.w: 1 = clear to black (compositing over a photograph).
    if (frame.params.z > 0.5 && frame.params.w < 0.5) {
        return textureSampleLevel(env_ggx, env_sampler, view_ray_world(p), 0.0).rgb;
    }
    return vec3<f32>(0.0);
}
