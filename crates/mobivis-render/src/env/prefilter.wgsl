// Environment prefiltering on the fragment path (no compute): one fullscreen
// triangle per cube face and mip; each fragment integrates the source cube
// around its direction. CPU twins: mobivis-bake/src/env (same formulas).
//
// Modes: 0 GGX split-sum prefilter (importance sampled with filtered importance
// sampling; an exact sum over a coarse mip for the widest lobes), 1 Lambert
// irradiance (exact sum over a ≤ 32² mip), 2 normalized Phong
// lobes, up to four exponents at once into four render targets.

struct Params {
    face: u32,
    samples: u32,
    mode: u32,
    bf_side: u32,     // GGX: > 0 = exact sum over the source mip of this side
    roughness: f32,   // perceptual; alpha = roughness²
    src_size: f32,    // side of the source's mip 0
    src_mips: f32,    // mip count of the source
    inv_size: f32,    // 1 / side of the target
    exponents: vec4f, // Phong exponents of targets 0..3
    n_lights: u32,    // bright texels taken out of `residual` (mobivis_data::env::extract_lights)
    light_norm: f32,  // GGX: ∫ D max(0, n·ω) dω (mobivis_data::env::ggx_lobe_integral)
    _pad0: u32,
    _pad1: u32,
};

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var src: texture_cube<f32>;
@group(0) @binding(2) var src_sampler: sampler;
// The source with its bright texels scaled down (what importance sampling reads),
// and the texels taken out: lights[2i] = direction, lights[2i + 1] = power.
@group(0) @binding(3) var residual: texture_cube<f32>;
@group(0) @binding(4) var<uniform> lights: array<vec4f, 512>;

const PI: f32 = 3.14159265358979;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let uv = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(uv * 2.0 - 1.0, 0.0, 1.0);
}

// Vulkan / OpenGL cube-map rule, as mobivis_data::env::face_direction.
fn face_direction(face: u32, s: f32, t: f32) -> vec3f {
    let sc = 2.0 * s - 1.0;
    let tc = 2.0 * t - 1.0;
    switch face {
        case 0u: { return vec3f(1.0, -tc, -sc); }
        case 1u: { return vec3f(-1.0, -tc, sc); }
        case 2u: { return vec3f(sc, 1.0, tc); }
        case 3u: { return vec3f(sc, -1.0, -tc); }
        case 4u: { return vec3f(sc, -tc, 1.0); }
        default: { return vec3f(-sc, -tc, -1.0); }
    }
}

// Van der Corput radical inverse with shifts only (GLSL ES 3.0 has no bitfieldReverse).
fn radical_inverse(i: u32) -> f32 {
    var b = i;
    b = (b << 16u) | (b >> 16u);
    b = ((b & 0x55555555u) << 1u) | ((b & 0xAAAAAAAAu) >> 1u);
    b = ((b & 0x33333333u) << 2u) | ((b & 0xCCCCCCCCu) >> 2u);
    b = ((b & 0x0F0F0F0Fu) << 4u) | ((b & 0xF0F0F0F0u) >> 4u);
    b = ((b & 0x00FF00FFu) << 8u) | ((b & 0xFF00FF00u) >> 8u);
    return f32(b) * 2.3283064365386963e-10;
}

fn hammersley(i: u32, n: u32) -> vec2f {
    return vec2f(f32(i) / f32(n), radical_inverse(i));
}

fn tangent_frame(n: vec3f) -> mat3x3f {
    var up = vec3f(0.0, 0.0, 1.0);
    if (abs(n.z) >= 0.999) {
        up = vec3f(1.0, 0.0, 0.0);
    }
    let t = normalize(cross(up, n));
    let b = cross(n, t);
    return mat3x3f(t, b, n);
}

// Source mip for a sample of density `pdf` (per steradian) among `count`:
// Křivánek & Colbert 2008 with a bias of +0.5 (theirs is +1; see
// mobivis_bake::env::fis_lod for why): lod = 0.5 log2(Ωs / Ωp) + 0.5.
fn fis_lod(pdf: f32, count: u32) -> f32 {
    let omega_s = 1.0 / (f32(count) * max(pdf, 1e-20));
    let omega_p = 4.0 * PI / (6.0 * p.src_size * p.src_size);
    return clamp(0.5 * log2(omega_s / omega_p) + 0.5, 0.0, p.src_mips - 1.0);
}

// Exact solid angle of texel (x, y) of a face of side s (as texel_solid_angle).
fn corner_area(a: f32, b: f32) -> f32 {
    return atan2(a * b, sqrt(a * a + b * b + 1.0));
}

fn texel_solid_angle(x: f32, y: f32, s: f32) -> f32 {
    let x0 = 2.0 * x / s - 1.0;
    let y0 = 2.0 * y / s - 1.0;
    let x1 = x0 + 2.0 / s;
    let y1 = y0 + 2.0 / s;
    return corner_area(x0, y0) - corner_area(x0, y1) - corner_area(x1, y0) + corner_area(x1, y1);
}

// GGX for wide lobes: Σ L D(h) max(0, n·ω) Ω / Σ D(h) max(0, n·ω) Ω over every
// texel of the source mip of side bf_side (mobivis_data::env::brute_force_side).
fn ggx_brute_force(n: vec3f, a2: f32) -> vec3f {
    let s = f32(p.bf_side);
    let lod = log2(p.src_size / s);
    var acc = vec3f(0.0);
    var wsum = 0.0;
    for (var face = 0u; face < 6u; face++) {
        for (var y = 0u; y < p.bf_side; y++) {
            for (var x = 0u; x < p.bf_side; x++) {
                let d = normalize(face_direction(face, (f32(x) + 0.5) / s, (f32(y) + 0.5) / s));
                let ndl = dot(n, d);
                if (ndl > 0.0) {
                    let noh = dot(n, normalize(d + n));
                    let den = noh * noh * (a2 - 1.0) + 1.0;
                    let w = a2 / (PI * den * den) * ndl * texel_solid_angle(f32(x), f32(y), s);
                    acc += textureSampleLevel(src, src_sampler, d, lod).rgb * w;
                    wsum += w;
                }
            }
        }
    }
    return acc / max(wsum, 1e-30);
}

fn ggx(n: vec3f) -> vec3f {
    if (p.roughness <= 0.0) {
        // The mirror: the source at the level whose texels match the target's.
        let lod = clamp(log2(p.src_size * p.inv_size), 0.0, p.src_mips - 1.0);
        return textureSampleLevel(src, src_sampler, n, lod).rgb;
    }
    let a = p.roughness * p.roughness;
    let a2 = a * a;
    if (p.bf_side > 0u) {
        return ggx_brute_force(n, a2);
    }
    let tbn = tangent_frame(n);
    var sum = vec3f(0.0);
    var weight = 0.0;
    for (var i = 0u; i < p.samples; i++) {
        let u = hammersley(i, p.samples);
        let phi = 2.0 * PI * u.y;
        let cos_t = sqrt(clamp((1.0 - u.x) / (1.0 + (a2 - 1.0) * u.x), 0.0, 1.0));
        let sin_t = sqrt(max(1.0 - cos_t * cos_t, 0.0));
        let h = tbn * vec3f(sin_t * cos(phi), sin_t * sin(phi), cos_t);
        let l = 2.0 * dot(n, h) * h - n;
        let ndl = dot(n, l);
        if (ndl > 0.0) {
            // V = N: pdf(l) = D(h) (n·h) / (4 v·h) = D(h) / 4.
            let d = a2 / (PI * pow(cos_t * cos_t * (a2 - 1.0) + 1.0, 2.0));
            let lod = fis_lod(d * 0.25, p.samples);
            sum += textureSampleLevel(residual, src_sampler, l, lod).rgb * ndl;
            weight += ndl;
        }
    }
    if (weight <= 0.0) {
        return textureSampleLevel(src, src_sampler, n, 0.0).rgb;
    }
    // The lights, exactly, over ∫ D max(0, n·ω) dω itself.
    let w_total = p.light_norm;
    var lit = vec3f(0.0);
    for (var i = 0u; i < p.n_lights; i++) {
        let dir = lights[2u * i].xyz;
        let ndl = dot(n, dir);
        if (ndl > 0.0) {
            let noh = dot(n, normalize(dir + n));
            let den = noh * noh * (a2 - 1.0) + 1.0;
            lit += lights[2u * i + 1u].xyz * (a2 / (PI * den * den) * ndl);
        }
    }
    return sum / weight + lit / w_total;
}

// Lambert irradiance E(n) = Σ L max(0, n·ω) Ω over every texel of the residual's
// mip of side bf_side (≤ 32²: the cosine lobe is smooth) plus the bright texels
// at their own directions, as the CPU's brute-force reference does.
fn lambert(n: vec3f) -> vec3f {
    let s = f32(p.bf_side);
    let lod = log2(p.src_size / s);
    var acc = vec3f(0.0);
    for (var face = 0u; face < 6u; face++) {
        for (var y = 0u; y < p.bf_side; y++) {
            for (var x = 0u; x < p.bf_side; x++) {
                let d = normalize(face_direction(face, (f32(x) + 0.5) / s, (f32(y) + 0.5) / s));
                let ndl = dot(n, d);
                if (ndl > 0.0) {
                    let w = ndl * texel_solid_angle(f32(x), f32(y), s);
                    acc += textureSampleLevel(residual, src_sampler, d, lod).rgb * w;
                }
            }
        }
    }
    // The bright texels, at their own directions.
    for (var i = 0u; i < p.n_lights; i++) {
        acc += lights[2u * i + 1u].xyz * max(dot(n, lights[2u * i].xyz), 0.0);
    }
    return acc;
}

fn phong(r: vec3f, e: f32) -> vec3f {
    let tbn = tangent_frame(r);
    var sum = vec3f(0.0);
    for (var i = 0u; i < p.samples; i++) {
        let u = hammersley(i, p.samples);
        let phi = 2.0 * PI * u.x;
        let cos_t = pow(1.0 - u.y, 1.0 / (e + 1.0));
        let sin_t = sqrt(max(1.0 - cos_t * cos_t, 0.0));
        let l = tbn * vec3f(sin_t * cos(phi), sin_t * sin(phi), cos_t);
        let pdf = (e + 1.0) / (2.0 * PI) * pow(cos_t, e);
        sum += textureSampleLevel(residual, src_sampler, l, fis_lod(pdf, p.samples)).rgb;
    }
    // The lobe is its own pdf: the estimate is the mean; the lights exactly.
    var lit = vec3f(0.0);
    for (var i = 0u; i < p.n_lights; i++) {
        let c = dot(r, lights[2u * i].xyz);
        if (c > 0.0) {
            lit += lights[2u * i + 1u].xyz * ((e + 1.0) / (2.0 * PI) * pow(c, e));
        }
    }
    return sum / f32(p.samples) + lit;
}

@fragment
fn fs_single(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    let n = normalize(face_direction(p.face, frag.x * p.inv_size, frag.y * p.inv_size));
    if (p.mode == 1u) {
        return vec4f(lambert(n), 1.0);
    }
    return vec4f(ggx(n), 1.0);
}

struct Phong4 {
    @location(0) a: vec4f,
    @location(1) b: vec4f,
    @location(2) c: vec4f,
    @location(3) d: vec4f,
};

@fragment
fn fs_phong(@builtin(position) frag: vec4f) -> Phong4 {
    let r = normalize(face_direction(p.face, frag.x * p.inv_size, frag.y * p.inv_size));
    var out: Phong4;
    out.a = vec4f(phong(r, p.exponents.x), 1.0);
    out.b = vec4f(phong(r, p.exponents.y), 1.0);
    out.c = vec4f(phong(r, p.exponents.z), 1.0);
    out.d = vec4f(phong(r, p.exponents.w), 1.0);
    return out;
}

// The Hammersley point i of n is (i / n, radical inverse of i): u.x picks
// θ, u.y picks φ in every sampler below, as in the CPU twins.

// Split-sum DFG table (Karis 2013) with the height-correlated Smith
// visibility (Heitz 2014), as Filament's libs/ibl: texel (x, y) holds
// (scale, bias) of F0 for n·v = (x + 0.5) / size and perceptual roughness
// (y + 0.5) / size (row 0 at the top = smoothest), alpha = roughness².
fn visibility(nov: f32, nol: f32, a: f32) -> f32 {
    let a2 = a * a;
    let gv = nol * sqrt(nov * nov * (1.0 - a2) + a2);
    let gl = nov * sqrt(nol * nol * (1.0 - a2) + a2);
    return 0.5 / (gv + gl);
}

@fragment
fn fs_dfg(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    let nov = frag.x * p.inv_size;
    let roughness = frag.y * p.inv_size;
    let a = roughness * roughness;
    let a2 = a * a;
    let v = vec3f(sqrt(1.0 - nov * nov), 0.0, nov);
    var r = vec2f(0.0);
    for (var i = 0u; i < p.samples; i++) {
        let u = hammersley(i, p.samples);
        let phi = 2.0 * PI * u.y;
        let cos_t = sqrt(clamp((1.0 - u.x) / (1.0 + (a2 - 1.0) * u.x), 0.0, 1.0));
        let sin_t = sqrt(max(1.0 - cos_t * cos_t, 0.0));
        let h = vec3f(sin_t * cos(phi), sin_t * sin(phi), cos_t);
        let l = 2.0 * dot(v, h) * h - v;
        let voh = clamp(dot(v, h), 0.0, 1.0);
        let nol = clamp(l.z, 0.0, 1.0);
        let noh = clamp(h.z, 0.0, 1.0);
        if (nol > 0.0 && voh > 0.0 && noh > 0.0) {
            let g = visibility(nov, nol, a) * nol * (voh / noh);
            let fc = pow(1.0 - voh, 5.0);
            r += vec2f(g * (1.0 - fc), g * fc);
        }
    }
    return vec4f(r * (4.0 / f32(p.samples)), 0.0, 1.0);
}
