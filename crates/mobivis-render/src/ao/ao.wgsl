// Screen-space ambient occlusion: every pass of the AO chain in one file.
// Prepended: pack.wgsl and shade.wgsl (the scene's `Frame` uniform, group 0,
// and its reconstruction functions `view_pos_linear` / `view_pos_hw`), then
// the configuration as constants (ao::AoSettings::constants):
//   ALGO        0 Crytek, 1 Alchemy, 2 HBAO, 3 StarCraft II, 4 GTAO
//   SAMPLES     depth taps per pixel and frame
//   KERNEL      0 Poisson (kernel data, tiled rotation), 1 random per pixel, 2 fixed
//   DEPTH_MODE  0 the hardware depth buffer, 1 linear depth (R32F / R16F), 2 stored view positions
//   RECON       0 similar triangles (view ray × linear depth), 1 inverse projection
//   NORMALS     0 RGBA16F xyz, 1 RGBA8 n/2 + 1/2, 2 RG8 octahedral
//   SCALE       full-resolution pixels per AO texel along each axis (1, 2, 4)
//   RADIUS_TAPS blur radius in AO texels
//   FINAL       the pass writes the displayed image (grey AO) instead of (ao, depth)
//
// Convention: the passes estimate the *ambient access* of
// mobivis_bake::ao (1 open, 0 enclosed) within the world radius R, the
// quantity the ray-traced reference measures. Intermediate targets hold
// (access, linear depth); depth 0 marks the background.

struct AoU {
    // x radius R (view units), y depth bias (view units), z near, w far
    a: vec4f,
    // x, y: cos and sin of this frame's kernel rotation; z: this frame's step jitter; w: frame index
    b: vec4f,
    // x: accumulation cap (frames), y: Alchemy σ, z: relative depth tolerance of the filters, w: this frame's radial shift
    c: vec4f,
    // xy: the full-resolution pixel of its block each AO texel reads this frame (progressive AO cycles it)
    d: vec4f,
    // previous frame's world → clip (progressive reprojection)
    prev_view_proj: mat4x4f,
    // hemisphere kernel (z up), unit directions
    kernel: array<vec4f, 32>,
    // disc kernel in xy
    disc: array<vec4f, 32>,
}

@group(1) @binding(0) var<uniform> ao: AoU;
@group(1) @binding(1) var g_normal: texture_2d<f32>;
@group(1) @binding(2) var g_depth: texture_2d<f32>;
// (cos, sin, step jitter, radial shift) of the tiled rotation, 8-bit unorm
@group(1) @binding(3) var t_rot: texture_2d<f32>;
@group(1) @binding(4) var t_src: texture_2d<f32>;
@group(1) @binding(5) var t_history: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let uv = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(uv * 2.0 - 1.0, 0.0, 1.0);
}

fn full_size() -> vec2<i32> {
    return vec2<i32>(frame.viewport.xy);
}

fn ao_size() -> vec2<i32> {
    return (full_size() + vec2<i32>(SCALE - 1)) / SCALE;
}

// The full-resolution pixel an AO texel stands for.
fn full_of(lo: vec2<i32>) -> vec2<i32> {
    return min(lo * SCALE + vec2<i32>(ao.d.xy), full_size() - vec2<i32>(1));
}

fn inside(c: vec2<i32>) -> bool {
    return all(c >= vec2<i32>(0)) && all(c < full_size());
}

// Linear depth from a hardware depth value, and back.
fn linearize(d: f32) -> f32 {
    let n = ao.a.z;
    let f = ao.a.w;
    return n * f / (f - d * (f - n));
}

fn delinearize(l: f32) -> f32 {
    let n = ao.a.z;
    let f = ao.a.w;
    return f * (l - n) / (l * (f - n));
}

// Linear depth (distance along −z) at a full-resolution pixel; 0 = background.
fn linear_depth(c: vec2<i32>) -> f32 {
    let t = textureLoad(g_depth, c, 0);
    if (DEPTH_MODE == 0u) {
        return select(linearize(t.r), 0.0, t.r >= 1.0);
    }
    if (DEPTH_MODE == 1u) {
        return t.r;
    }
    return select(-t.z, 0.0, t.w <= 0.0);
}

// View-space position at a full-resolution pixel (w = 0: background).
fn view_pos(c: vec2<i32>) -> vec4f {
    let p = vec2f(c) + vec2f(0.5);
    let t = textureLoad(g_depth, c, 0);
    if (DEPTH_MODE == 2u) {
        return vec4f(t.xyz, select(1.0, 0.0, t.w <= 0.0));
    }
    var hw: f32;
    var lin: f32;
    if (DEPTH_MODE == 0u) {
        if (t.r >= 1.0) {
            return vec4f(0.0);
        }
        hw = t.r;
        if (RECON == 0u) {
            lin = linearize(hw);
        }
    } else {
        if (t.r <= 0.0) {
            return vec4f(0.0);
        }
        lin = t.r;
        if (RECON == 1u) {
            hw = delinearize(lin);
        }
    }
    if (RECON == 1u) {
        return vec4f(view_pos_hw(p, hw), 1.0);
    }
    return vec4f(view_pos_linear(p, lin), 1.0);
}

// The view-space normal at a full-resolution pixel.
fn view_normal(c: vec2<i32>) -> vec3f {
    let t = textureLoad(g_normal, c, 0);
    var n: vec3f;
    if (NORMALS == 0u) {
        n = t.xyz;
    } else if (NORMALS == 1u) {
        n = t.xyz * 2.0 - vec3f(1.0);
    } else {
        n = oct_decode(t.xy);
    }
    return normalize((frame.view * vec4f(n, 0.0)).xyz);
}

// View space → continuous full-resolution pixel coordinates.
fn to_pixel(q: vec3f) -> vec2f {
    let z = max(-q.z, 1e-6);
    let ndc = vec2f(q.x / (z * frame.viewport.z * frame.viewport.w), q.y / (z * frame.viewport.z));
    return vec2f((ndc.x * 0.5 + 0.5) * frame.viewport.x, (0.5 - ndc.y * 0.5) * frame.viewport.y);
}

fn hash_u(x: u32) -> u32 {
    var v = x * 747796405u + 2891336453u;
    v = ((v >> ((v >> 28u) + 4u)) ^ v) * 277803737u;
    return (v >> 22u) ^ v;
}

fn hash01(lo: vec2<i32>, i: u32) -> f32 {
    let k = hash_u(u32(lo.x) * 73856093u ^ u32(lo.y) * 19349663u ^ hash_u(i + u32(ao.b.w) * 977u));
    return f32(k >> 8u) / 16777216.0;
}

// The per-pixel kernel rotation: (cos, sin, step jitter, radial shift),
// this frame's turn included.
fn rotation(lo: vec2<i32>) -> vec4f {
    var r: vec4f;
    if (KERNEL == 1u) {
        let a = hash01(lo, 1000u) * 6.2831853;
        r = vec4f(cos(a), sin(a), hash01(lo, 1001u), 0.0);
    } else if (KERNEL == 2u) {
        r = vec4f(1.0, 0.0, 0.5, 0.5);
    } else {
        let t = textureLoad(t_rot, lo & vec2<i32>(3), 0);
        r = vec4f(normalize(t.xy * 2.0 - vec2f(1.0)), t.z, t.w);
    }
    let f = ao.b.xy;
    return vec4f(r.x * f.x - r.y * f.y, r.x * f.y + r.y * f.x, fract(r.z + ao.b.z), fract(r.w + ao.c.w));
}

fn rotate2(v: vec2f, r: vec4f) -> vec2f {
    return vec2f(v.x * r.x - v.y * r.y, v.x * r.y + v.y * r.x);
}

// Hemisphere sample i of n (z up) before rotation, scaled by its length
// fraction in [¼, 1]. The kernel's disc radii (area coordinate r²) are
// shifted by the pixel's radial shift / n, so neighbouring pixels use other
// elevations (a Cranley–Patterson rotation of the stratified kernel: the
// union stays cosine-distributed); the length fractions are evenly spaced
// and shifted by the step jitter, so no direction keeps one length.
fn hemi(i: u32, n: u32, lo: vec2<i32>, r: vec4f) -> vec3f {
    if (KERNEL == 1u) {
        let q = sqrt(hash01(lo, 3u * i));
        let a = hash01(lo, 3u * i + 1u) * 6.2831853;
        let d = vec3f(q * cos(a), q * sin(a), sqrt(max(1.0 - q * q, 0.0)));
        return d * mix(0.25, 1.0, hash01(lo, 3u * i + 2u));
    }
    let k = ao.kernel[i].xy;
    let u = dot(k, k);
    let u2 = fract(u + r.w / f32(n));
    let xy = select(vec2f(sqrt(u2), 0.0), k * sqrt(u2 / u), u > 1e-12);
    let d = vec3f(xy, sqrt(max(1.0 - u2, 0.0)));
    return d * mix(0.25, 1.0, fract((f32(i) + 0.5) / f32(n) + r.z));
}

// Disc sample i before rotation.
fn disc(i: u32, lo: vec2<i32>, r: vec4f) -> vec2f {
    if (KERNEL == 1u) {
        let r = sqrt(hash01(lo, 3u * i));
        let a = hash01(lo, 3u * i + 1u) * 6.2831853;
        return vec2f(r * cos(a), r * sin(a));
    }
    let k = ao.disc[i].xy;
    let u = dot(k, k);
    let u2 = fract(u + r.w / f32(SAMPLES));
    return select(vec2f(sqrt(u2), 0.0), k * sqrt(u2 / u), u > 1e-12);
}

// 1 where the view-space point q lies behind the depth buffer by less than R.
fn occluded(q: vec3f) -> f32 {
    let c = vec2<i32>(floor(to_pixel(q)));
    if (!inside(c)) {
        return 0.0;
    }
    let ls = linear_depth(c);
    let lq = -q.z;
    let behind = ls > 0.0 && ls < lq - ao.a.y && lq - ls < ao.a.x;
    return select(0.0, 1.0, behind);
}

// Crytek: points in a sphere around p, compared with the depth buffer; no
// normals. The kernel is mirrored in pairs through p, so a plane always has
// exactly half of them behind it: access = 2 × the unoccluded fraction.
fn crytek(p: vec3f, lo: vec2<i32>, r: vec4f) -> f32 {
    var occ = 0.0;
    let pairs = max(SAMPLES / 2u, 1u);
    for (var i = 0u; i < pairs; i++) {
        let k = hemi(i, pairs, lo, r);
        let d = vec3f(rotate2(k.xy, r), k.z) * ao.a.x;
        occ += occluded(p + d) + occluded(p - d);
    }
    return clamp(2.0 * (1.0 - occ / f32(2u * pairs)), 0.0, 1.0);
}

// The orthonormal frame around n (Duff et al. 2017).
fn frame_of(n: vec3f) -> mat3x3f {
    let s = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    return mat3x3f(vec3f(1.0 + s * n.x * n.x * a, s * b, -s * n.x), vec3f(b, s + n.y * n.y * a, -n.y), n);
}

// StarCraft II: a normal-oriented (cosine-weighted) hemisphere of points,
// depth comparison with a range check.
fn sc2(p: vec3f, n: vec3f, lo: vec2<i32>, r: vec4f) -> f32 {
    let m = frame_of(n);
    let origin = p + n * ao.a.y;
    var occ = 0.0;
    for (var i = 0u; i < SAMPLES; i++) {
        let k = hemi(i, SAMPLES, lo, r);
        occ += occluded(origin + m * vec3f(rotate2(k.xy, r), k.z) * ao.a.x);
    }
    return 1.0 - occ / f32(SAMPLES);
}

// The radius R at depth `l`, in full-resolution pixels.
fn radius_px(l: f32) -> f32 {
    return ao.a.x / (l * frame.viewport.z) * 0.5 * frame.viewport.y;
}

// Alchemy (McGuire et al. 2011): the obscurance estimator over points of a
// screen-space disc of radius R, with a range check.
fn alchemy(p: vec3f, n: vec3f, c: vec2<i32>, lo: vec2<i32>, r: vec4f) -> f32 {
    let rpx = radius_px(-p.z);
    let center = vec2f(c) + vec2f(0.5);
    let r2 = ao.a.x * ao.a.x;
    var sum = 0.0;
    for (var i = 0u; i < SAMPLES; i++) {
        let s = vec2<i32>(floor(center + rotate2(disc(i, lo, r), r) * rpx));
        if (!inside(s)) {
            continue;
        }
        let q = view_pos(s);
        if (q.w == 0.0) {
            continue;
        }
        let v = q.xyz - p;
        let vv = dot(v, v);
        if (vv < r2) {
            sum += max(dot(v, n) - ao.a.y, 0.0) / (vv + 1e-4 * r2);
        }
    }
    return max(1.0 - 2.0 * ao.c.y * ao.a.x * sum / f32(SAMPLES), 0.0);
}

const HBAO_DIRS: u32 = 4u;

// HBAO (Bavoil et al. 2008): horizon search along screen directions,
// normal-based tangent plane, attenuation 1 − r²/R².
fn hbao(p: vec3f, n: vec3f, c: vec2<i32>, lo: vec2<i32>, r: vec4f) -> f32 {
    let steps = max(SAMPLES / HBAO_DIRS, 1u);
    let rpx = radius_px(-p.z);
    let step_px = max(rpx / f32(steps), 1.0);
    let center = vec2f(c) + vec2f(0.5);
    let r2 = ao.a.x * ao.a.x;
    var occ = 0.0;
    for (var d = 0u; d < HBAO_DIRS; d++) {
        let a = 6.2831853 * f32(d) / f32(HBAO_DIRS);
        let dir = rotate2(vec2f(cos(a), sin(a)), r);
        var sin_h = 0.0;
        for (var s = 0u; s < steps; s++) {
            let t = (f32(s) + r.z) * step_px + 1.0;
            let sp = vec2<i32>(floor(center + dir * t));
            if (!inside(sp)) {
                break;
            }
            let q = view_pos(sp);
            if (q.w == 0.0) {
                continue;
            }
            let v = q.xyz - p;
            let vv = dot(v, v);
            if (vv < r2 && vv > 0.0) {
                let sh = (dot(v, n) - ao.a.y) / sqrt(vv);
                if (sh > sin_h) {
                    occ += (sh - sin_h) * (1.0 - vv / r2);
                    sin_h = sh;
                }
            }
        }
    }
    return clamp(1.0 - occ / f32(HBAO_DIRS), 0.0, 1.0);
}

const GTAO_SLICES: u32 = 2u;
// The share of the radius over which a sample's weight falls to 0 (XeGTAO's
// falloff range, 0.615 by default there; 0.2 measured closer to the
// reference's hard radius).
const GTAO_FALLOFF: f32 = 0.2;

fn fast_acos(x: f32) -> f32 {
    return acos(clamp(x, -1.0, 1.0));
}

// GTAO (Jimenez et al. 2016): two horizons per slice, the cosine-weighted
// visibility of the slice integrated in closed form around the projected normal.
fn gtao(p: vec3f, n: vec3f, c: vec2<i32>, lo: vec2<i32>, r: vec4f) -> f32 {
    let steps = max(SAMPLES / (2u * GTAO_SLICES), 1u);
    let rpx = radius_px(-p.z);
    let step_px = max(rpx / f32(steps), 1.0);
    let center = vec2f(c) + vec2f(0.5);
    let v = normalize(-p);
    let fall_range = GTAO_FALLOFF * ao.a.x;
    let fall_mul = -1.0 / fall_range;
    let fall_add = (ao.a.x - fall_range) / fall_range + 1.0;
    var vis = 0.0;
    for (var sl = 0u; sl < GTAO_SLICES; sl++) {
        let a = 3.14159265 * f32(sl) / f32(GTAO_SLICES);
        let omega = rotate2(vec2f(cos(a), sin(a)), r);
        // Screen y grows downwards, view y upwards.
        let dir = vec3f(omega.x, -omega.y, 0.0);
        let ortho = dir - v * dot(dir, v);
        let axis = normalize(cross(ortho, v));
        let pn = n - axis * dot(n, axis);
        let pl = length(pn);
        if (pl < 1e-4) {
            vis += 1.0;
            continue;
        }
        let cos_n = clamp(dot(pn, v) / pl, -1.0, 1.0);
        let ang_n = select(-1.0, 1.0, dot(ortho, pn) >= 0.0) * fast_acos(cos_n);
        let low0 = cos(ang_n + 1.5707963);
        let low1 = cos(ang_n - 1.5707963);
        var h0 = low0;
        var h1 = low1;
        for (var s = 0u; s < steps; s++) {
            let t = (f32(s) + r.z) * step_px + 1.0;
            for (var side = 0u; side < 2u; side++) {
                let sgn = select(-1.0, 1.0, side == 0u);
                let sp = vec2<i32>(floor(center + omega * t * sgn));
                if (!inside(sp)) {
                    continue;
                }
                let q = view_pos(sp);
                if (q.w == 0.0) {
                    continue;
                }
                let dv = q.xyz - p;
                let dist = length(dv);
                if (dist <= 0.0) {
                    continue;
                }
                let w = clamp(dist * fall_mul + fall_add, 0.0, 1.0);
                let shc = dot(dv / dist, v);
                if (side == 0u) {
                    h0 = max(h0, mix(low0, shc, w));
                } else {
                    h1 = max(h1, mix(low1, shc, w));
                }
            }
        }
        // h0 is the horizon on +omega, h1 on −omega.
        var a1 = fast_acos(h0);
        var a0 = -fast_acos(h1);
        a0 = ang_n + clamp(a0 - ang_n, -1.5707963, 1.5707963);
        a1 = ang_n + clamp(a1 - ang_n, -1.5707963, 1.5707963);
        let sin_n = sin(ang_n);
        let i0 = (cos_n + 2.0 * a0 * sin_n - cos(2.0 * a0 - ang_n)) * 0.25;
        let i1 = (cos_n + 2.0 * a1 * sin_n - cos(2.0 * a1 - ang_n)) * 0.25;
        vis += pl * (i0 + i1);
    }
    // Not clamped above: with two slices a pixel's estimate scatters
    // around 1 on open surfaces, and the filters average it back to 1.
    return max(vis / f32(GTAO_SLICES), 0.0);
}

// What an AO-resolution pass writes: (access, depth), or the grey image when FINAL.
fn out(a: f32, l: f32) -> vec4f {
    if (FINAL) {
        return vec4f(a, a, a, 1.0);
    }
    return vec4f(a, l, 0.0, 0.0);
}

@fragment
fn fs_ao(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    let lo = vec2<i32>(frag.xy);
    let c = full_of(lo);
    let p4 = view_pos(c);
    if (p4.w == 0.0) {
        return out(1.0, 0.0);
    }
    let p = p4.xyz;
    let r = rotation(lo);
    var a: f32;
    if (ALGO == 0u) {
        a = crytek(p, lo, r);
    } else {
        let n = view_normal(c);
        if (ALGO == 1u) {
            a = alchemy(p, n, c, lo, r);
        } else if (ALGO == 2u) {
            a = hbao(p, n, c, lo, r);
        } else if (ALGO == 3u) {
            a = sc2(p, n, lo, r);
        } else {
            a = gtao(p, n, c, lo, r);
        }
    }
    return out(a, -p.z);
}

// Filter weight of a neighbour (depth `l`, normal `n`) of a centre (`l0`, `n0`).
fn edge_weight(l: f32, l0: f32, n: vec3f, n0: vec3f) -> f32 {
    if (l <= 0.0) {
        return 0.0;
    }
    let dz = (l - l0) / (ao.c.z * l0);
    let dn = max(dot(n, n0), 0.0);
    let dn2 = dn * dn;
    return exp(-dz * dz) * dn2 * dn2 * dn2 * dn2;
}

fn gauss(d2: f32) -> f32 {
    let sigma = max(f32(RADIUS_TAPS) * 0.5, 0.5);
    return exp(-d2 / (2.0 * sigma * sigma));
}

// 4 × 4 box, the size of the rotation tile.
@fragment
fn fs_box(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    let lo = vec2<i32>(frag.xy);
    let c0 = textureLoad(t_src, lo, 0);
    if (c0.g <= 0.0) {
        return out(1.0, 0.0);
    }
    var sum = 0.0;
    var wsum = 0.0;
    for (var y = -2; y < 2; y++) {
        for (var x = -2; x < 2; x++) {
            let s = clamp(lo + vec2<i32>(x, y), vec2<i32>(0), ao_size() - vec2<i32>(1));
            let t = textureLoad(t_src, s, 0);
            if (t.g > 0.0) {
                sum += t.r;
                wsum += 1.0;
            }
        }
    }
    return out(sum / max(wsum, 1.0), c0.g);
}

// Bilateral filter, depth- and normal-aware, over a (2r+1)² window (the full
// 2D filter) or one axis of it (the separable passes).
fn bilateral(lo: vec2<i32>, axis: vec2<i32>, full2d: bool) -> vec4f {
    let c0 = textureLoad(t_src, lo, 0);
    if (c0.g <= 0.0) {
        return out(1.0, 0.0);
    }
    let n0 = view_normal(full_of(lo));
    var sum = 0.0;
    var wsum = 0.0;
    let r = RADIUS_TAPS;
    let ry = select(0, r, full2d);
    for (var j = -ry; j <= ry; j++) {
        for (var i = -r; i <= r; i++) {
            let o = select(axis * i, vec2<i32>(i, j), full2d);
            let s = clamp(lo + o, vec2<i32>(0), ao_size() - vec2<i32>(1));
            let t = textureLoad(t_src, s, 0);
            let w = gauss(f32(dot(o, o))) * edge_weight(t.g, c0.g, view_normal(full_of(s)), n0);
            sum += t.r * w;
            wsum += w;
        }
    }
    return out(select(c0.r, sum / wsum, wsum > 1e-6), c0.g);
}

@fragment
fn fs_bilateral(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    return bilateral(vec2<i32>(frag.xy), vec2<i32>(0), true);
}

@fragment
fn fs_bilateral_h(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    return bilateral(vec2<i32>(frag.xy), vec2<i32>(1, 0), false);
}

@fragment
fn fs_bilateral_v(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    return bilateral(vec2<i32>(frag.xy), vec2<i32>(0, 1), false);
}

// Joint bilateral upsampling to full resolution: the four AO texels around
// the pixel, bilinear weights times depth and normal similarity to the
// pixel's own (the normals of the pixels the texels stand for); the
// closest in depth where none is similar. `l0` > 0 is the pixel's depth.
fn upsampled(frag: vec2f, c: vec2<i32>, l0: f32) -> f32 {
    if (SCALE == 1) {
        return textureLoad(t_src, c, 0).r;
    }
    let n0 = view_normal(c);
    let u = (frag - vec2f(0.5) - ao.d.xy) / f32(SCALE);
    let i0 = vec2<i32>(floor(u));
    let f = u - floor(u);
    var sum = 0.0;
    var wsum = 0.0;
    var best = 1.0;
    var best_dz = 1e30;
    for (var k = 0; k < 4; k++) {
        let o = vec2<i32>(k & 1, k >> 1u);
        let s = clamp(i0 + o, vec2<i32>(0), ao_size() - vec2<i32>(1));
        let t = textureLoad(t_src, s, 0);
        if (t.g <= 0.0) {
            continue;
        }
        let bw = select(1.0 - f.x, f.x, o.x == 1) * select(1.0 - f.y, f.y, o.y == 1);
        let dz = abs(t.g - l0) / (ao.c.z * l0);
        let dn = max(dot(view_normal(full_of(s)), n0), 0.0);
        let dn2 = dn * dn;
        let w = (bw + 1e-3) * exp(-dz * dz) * dn2 * dn2;
        sum += t.r * w;
        wsum += w;
        if (dz < best_dz) {
            best_dz = dz;
            best = t.r;
        }
    }
    return select(best, sum / wsum, wsum > 1e-4);
}

@fragment
fn fs_upsample(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    let c = vec2<i32>(frag.xy);
    let l0 = linear_depth(c);
    if (l0 <= 0.0) {
        return vec4f(1.0);
    }
    let a = upsampled(frag.xy, c, l0);
    return vec4f(a, a, a, 1.0);
}

struct Accumulated {
    @location(0) display: vec4f,
    // (access, depth, frames)
    @location(1) history: vec4f,
}

// Progressive AO at full resolution: this frame's AO (upsampled from the
// pixels of the blocks it read this frame, which cycle, so that a still
// camera gathers every full-resolution pixel) blended into the history,
// reprojected through the previous camera; a history pixel whose depth
// disagrees with the reprojected point's (a disocclusion) is dropped.
@fragment
fn fs_accumulate(@builtin(position) frag: vec4f) -> Accumulated {
    var o: Accumulated;
    let c = vec2<i32>(frag.xy);
    let l0 = linear_depth(c);
    if (l0 <= 0.0) {
        o.display = vec4f(1.0);
        o.history = vec4f(1.0, 0.0, 0.0, 0.0);
        return o;
    }
    let cur = upsampled(frag.xy, c, l0);
    var a = cur;
    var n = 0.0;
    let p = view_pos(c);
    let clip = ao.prev_view_proj * (frame.inv_view * vec4f(p.xyz, 1.0));
    if (clip.w > 0.0) {
        let ndc = clip.xy / clip.w;
        let px = vec2f((ndc.x * 0.5 + 0.5) * frame.viewport.x, (0.5 - ndc.y * 0.5) * frame.viewport.y);
        let pc = vec2<i32>(floor(px));
        if (inside(pc)) {
            let h = textureLoad(t_history, pc, 0);
            if (h.g > 0.0 && abs(h.g - clip.w) < ao.c.z * clip.w) {
                n = min(h.b, ao.c.x - 1.0);
                a = mix(h.r, cur, 1.0 / (n + 1.0));
            }
        }
    }
    o.display = vec4f(a, a, a, 1.0);
    o.history = vec4f(a, l0, n + 1.0, 0.0);
    return o;
}
