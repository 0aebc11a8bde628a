// GPU ray casting: one fullscreen triangle, one ray per fragment. Prepended
// too, the pipeline's variant as constants: `MODE` (RenderMode::index),
// `SHADE` (composite shades with the gradient), `SKIP` (rays read the brick
// occupancy), `CLIP` (a crop box or planes), `BACKDROP` (opaque geometry),
// `RGB` (RGB block texels: the value is the channels' mean), `GRADOP`
// (opacity times the gradient opacity, a value × gradient-magnitude function),
// `TF2D` (colour and opacity from the 2D transfer-function table), `ANALYTIC`
// (the 1D function in closed form, a sum of clamped ramps, instead of the
// table: `tf_closed_form(u)`, generated unrolled per piece count in mod.rs)
// and `CORRECT` (its opacity corrected for a step other than a voxel),
// `SHADOW` (volume shadows: composite shading lit from a light and
// attenuated by a transmittance grid, `shadow_at(pos)`, whose binding mod.rs
// appends only then — the minimal tier has no 3D textures).
// Software rasterizers run a branch's body for every lane when a uniform
// says no lane takes it, so what a frame does not use is compiled out. The math
// is documented in mobivis_data::raycast and mirrored by the CPU reference
// (mobivis-bake/src/raycast.rs); keep the two in step. Prepended: the
// volume binding (1) and `sample_tc(tc) -> f32`, the trilinear texel value
// at texture coordinates tc in [0, 1]³ with clamp-to-edge — a 3D texture
// fetch, or two bilinear fetches of a mosaic and a lerp (volume/mod.rs).

struct Params {
    eye: vec4f,        // xyz eye / image-plane centre
    forward: vec4f,    // xyz unit view direction, w = step (world)
    right: vec4f,      // xyz scaled right, w = image width
    up: vec4f,         // xyz scaled up, w = image height
    half_extent: vec4f,// xyz box half size
    inv_extent: vec4f, // xyz 1 / extent
    texel: vec4f,      // xyz 1 / dims
    spacing: vec4f,    // xyz spacing, w = gradient epsilon
    value: vec4f,      // x scale, y offset (value = texel * x + y), z LUT lo, w LUT 1/(hi - lo)
    window: vec4f,     // x lo, y 1/(hi - lo), z iso value (MinIP: the object threshold)
    light: vec4f,      // ambient, diffuse, specular, shininess
    iso_color: vec4f,  // rgb
    flags: vec4u,      // x mode, y jitter, z shade, w max samples
    lut: vec4f,        // x LUT size, y 1 = the camera's (right, up, forward) is mirrored (box winding)
    mosaic: vec4f,     // mosaic: x tiles per row, y tiles per page, zw tile stride (texels)
    mosaic_page: vec4f,// mosaic: x page width, y page height, z slices, w slices per tile (1, or 4 in RGBA)
    channels: vec4f,   // weights of the texel's channels (R; or the mean of RGB for BC1 / ETC2)
    tc_scale: vec4f,   // 3D: xyz texture coordinates of the volume's far corner (padding to whole blocks)
    skip: vec4f,       // empty-space skipping: xyz bricks per axis, w 1 = on
    brick: vec4f,      // x brick side in voxels
    clip: vec4f,       // x clip planes, y 1 = crop box, z 1 = backdrop, w this pass's sample offset (steps)
    crop_lo: vec4f,    // xyz crop box min (volume frame)
    crop_hi: vec4f,    // xyz crop box max
    planes: array<vec4f, 6>, // xyz unit normal, w offset: keeps dot(n, p) >= w
    gradop: vec4f,     // x largest gradient magnitude of the gradient-opacity table; 2D table: y top gradient, zw size
    gradop_table: array<vec4f, 64>, // 256 gradient-opacity factors, four per vec4
    tf_base: vec4f,    // closed form (mobivis_data::transfer::AnalyticTf): RGBA below the first points
    tf_counts: vec4f,  // x colour pieces, y opacity pieces, z step in voxels
    tf_cx: array<vec4f, 7>, // colour pieces: x start (u), y 1 / length
    tf_cd: array<vec4f, 7>, // colour pieces: rgb rise
    tf_a: array<vec4f, 7>,  // opacity pieces: x start, y 1 / length, z rise
    shadow: vec4f,     // volume shadows: xyz unit direction toward the light
};

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(2) var volume_sampler: sampler;
// The transfer-function table, LUT_SIZE RGBA entries (mod.rs: lut_table).
@group(0) @binding(3) var<uniform> lut_table: array<vec4f, 1024>;
// Brick occupancy (mobivis_data::bricks): texel (x, y + z · bricks.y) is 1
// where rays must sample brick (x, y, z).
@group(0) @binding(5) var occupancy: texture_2d<f32>;

// Opaque geometry (mobivis_data::raycast::Backdrop): linear depth along
// the view direction and colour, read at the nearest texel.
@group(0) @binding(7) var backdrop_depth: texture_2d<f32>;
@group(0) @binding(8) var backdrop_color: texture_2d<f32>;

// The 2D transfer function (mobivis_data::transfer2d::Table2d): RGBA
// premultiplied by opacity, value along x, gradient magnitude along y.
@group(0) @binding(9) var tf2d_table: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let uv = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(uv * 2.0 - 1.0, 0.0, 1.0);
}

// The camera of the ray caster as a projection: a point at d from the eye
// is at ndc (d·right / |right|², d·up / |up|²), divided by d·forward in
// perspective — the pixel whose ray passes through it.
fn project(pos: vec3f) -> vec4f {
    let d = pos - p.eye.xyz;
    let x = dot(d, p.right.xyz) / dot(p.right.xyz, p.right.xyz);
    let y = dot(d, p.up.xyz) / dot(p.up.xyz, p.up.xyz);
    let w = select(1.0, dot(d, p.forward.xyz), p.eye.w < 0.5);
    return vec4f(x, y, 0.5 * w, w);
}

// The box's 12 triangles, corner c at (bit 0: x, bit 1: y, bit 2: z) of
// ±half extent, counter-clockwise seen from outside.
const BOX: array<u32, 36> = array<u32, 36>(
    0u, 2u, 3u, 0u, 3u, 1u, // -z
    4u, 5u, 7u, 4u, 7u, 6u, // +z
    0u, 4u, 6u, 0u, 6u, 2u, // -x
    1u, 3u, 7u, 1u, 7u, 5u, // +x
    0u, 1u, 5u, 0u, 5u, 4u, // -y
    2u, 6u, 7u, 2u, 7u, 3u, // +y
);

// Proxy geometry: the box's back faces (the pipeline culls front faces), so
// only pixels whose rays meet the box run the fragment shader — from outside
// the box or inside it. Mirrored cameras swap each triangle's winding.
@vertex
fn vs_box(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    var k = i % 3u;
    if (p.lut.y > 0.5 && k != 0u) {
        k = 3u - k;
    }
    let c = BOX[i - i % 3u + k];
    let corner = vec3f(f32(c & 1u), f32((c >> 1u) & 1u), f32((c >> 2u) & 1u)) * 2.0 - 1.0;
    return project(corner * p.half_extent.xyz);
}

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn value_at(pos: vec3f) -> f32 {
    let tc = pos * p.inv_extent.xyz + 0.5;
    return sample_tc(tc) * p.value.x + p.value.y;
}

// What the gradient and the shading read of the uniform, loaded once per
// ray (llvmpipe reloads uniforms inside the sample loop at every texture
// fetch). `gradient_at` is the central-difference gradient (value per mm),
// `shade_at` two-sided Blinn–Phong from the headlight.
struct GradConsts {
    inv_extent: vec3f,
    tc: vec3f,     // tc_scale()
    texel: vec3f,  // 1 / dims, in scaled texture coordinates
    scale: vec3f,  // value scale / (2 spacing)
    eps: f32,
    light: vec4f,
    sun: vec3f,    // toward the shadows' light
};

fn grad_consts() -> GradConsts {
    let s = tc_scale();
    return GradConsts(
        p.inv_extent.xyz, s, p.texel.xyz * s, p.value.x / (2.0 * p.spacing.xyz), p.spacing.w, p.light, p.shadow.xyz
    );
}

// Composite shading at `pos`: `shade_at`, or with volume shadows two-sided
// Blinn–Phong from the shadows' light, its diffuse and specular terms times
// the transmittance at `pos` (the CPU twin is Ctx::shade_lit).
fn shade_lit(gc: GradConsts, rgb: vec3f, g: vec3f, dir: vec3f, pos: vec3f) -> vec3f {
    if (!SHADOW) {
        return shade_at(gc, rgb, g, dir);
    }
    let t = shadow_at(pos);
    let len = length(g);
    if (len <= gc.eps) {
        return rgb * (gc.light.x + (1.0 - gc.light.x) * t);
    }
    let n = g / len;
    let h = normalize(gc.sun - dir);
    let ndl = abs(dot(n, gc.sun));
    let ndh = abs(dot(n, h));
    return rgb * (gc.light.x + t * gc.light.y * ndl) + vec3f(t * gc.light.z * pow(ndh, gc.light.w));
}

fn gradient_at(gc: GradConsts, pos: vec3f) -> vec3f {
    let tc = (pos * gc.inv_extent + 0.5) * gc.tc;
    let dx = vec3f(gc.texel.x, 0.0, 0.0);
    let dy = vec3f(0.0, gc.texel.y, 0.0);
    let dz = vec3f(0.0, 0.0, gc.texel.z);
    let gx = sample_scaled(tc + dx) - sample_scaled(tc - dx);
    let gy = sample_scaled(tc + dy) - sample_scaled(tc - dy);
    let gz = sample_scaled(tc + dz) - sample_scaled(tc - dz);
    return vec3f(gx, gy, gz) * gc.scale;
}

fn shade_at(gc: GradConsts, rgb: vec3f, g: vec3f, dir: vec3f) -> vec3f {
    let len = length(g);
    if (len <= gc.eps) {
        return rgb;
    }
    let ndl = abs(dot(g / len, -dir));
    return rgb * (gc.light.x + gc.light.y * ndl) + vec3f(gc.light.z * pow(ndl, gc.light.w));
}

// Headlight shading at `pos` (iso surfaces, the slice passes).
fn shade(rgb: vec3f, pos: vec3f, dir: vec3f) -> vec3f {
    let gc = grad_consts();
    return shade_at(gc, rgb, gradient_at(gc, pos), dir);
}

// Two table entries and a lerp: exactly the CPU twin's lut_lookup (no
// format conversion or filter-weight rounding).
fn lut_at(v: f32) -> vec4f {
    return lut_at_u((v - p.value.z) * p.value.w);
}

// The table at u in [0, 1] over its value range.
fn lut_at_u(u: f32) -> vec4f {
    let n = p.lut.x;
    let x = clamp(u, 0.0, 1.0) * (n - 1.0);
    let i = min(floor(x), n - 2.0);
    let a = lut_table[u32(i)];
    let b = lut_table[u32(i) + 1u];
    return mix(a, b, x - i);
}

// The gradient-opacity factor at gradient magnitude `gmag`: the table over [0, gradop.x] read
// with a lerp (the CPU twin is Ctx::gradient_opacity).
fn gradient_opacity(gmag: f32) -> f32 {
    let x = clamp(gmag / p.gradop.x, 0.0, 1.0) * 255.0;
    let i = min(floor(x), 254.0);
    let k = u32(i);
    let a = p.gradop_table[k / 4u][k % 4u];
    let b = p.gradop_table[(k + 1u) / 4u][(k + 1u) % 4u];
    return mix(a, b, x - i);
}

// The 2D table at u in [0, 1] over the value range and gradient magnitude
// g: four texels and two lerps, then the colour divided by the opacity
// (the CPU twin is Table2d::lookup).
fn tf2d_at(u: f32, g: f32) -> vec4f {
    let n = p.gradop.zw;
    let x = clamp(u, 0.0, 1.0) * (n.x - 1.0);
    let y = clamp(g / p.gradop.y, 0.0, 1.0) * (n.y - 1.0);
    let i = min(floor(x), n.x - 2.0);
    let k = min(floor(y), n.y - 2.0);
    let c = vec2i(i32(i), i32(k));
    let lo = mix(textureLoad(tf2d_table, c, 0), textureLoad(tf2d_table, c + vec2i(1, 0), 0), x - i);
    let hi = mix(textureLoad(tf2d_table, c + vec2i(0, 1), 0), textureLoad(tf2d_table, c + vec2i(1, 1), 0), x - i);
    let e = mix(lo, hi, y - k);
    let inv = select(0.0, 1.0 / e.a, e.a > 0.0);
    return vec4f(e.rgb * inv, e.a);
}

// The closed-form transfer function's constants (tf_closed_form, appended
// per variant), read from the uniform once per ray: llvmpipe does not hoist
// uniform loads out of the sample loop past its texture fetches.
struct ClosedForm {
    base: vec4f,
    step: f32,
    cx: array<vec4f, 7>,
    cd: array<vec4f, 7>,
    a: array<vec4f, 7>,
};

fn closed_form() -> ClosedForm {
    return ClosedForm(p.tf_base, p.tf_counts.z, p.tf_cx, p.tf_cd, p.tf_a);
}

fn window(v: f32) -> f32 {
    return clamp((v - p.window.x) * p.window.y, 0.0, 1.0);
}

// The brick holding `pos`: where the ray leaves it (x) and whether it is
// empty (y = 1); the CPU twin is Ctx::empty_brick_exit.
fn brick_at(origin: vec3f, dir: vec3f, pos: vec3f) -> vec2f {
    let vd = vec3f(1.0) / p.texel.xyz;
    let bs = p.brick.x;
    let b = clamp(floor((pos * p.inv_extent.xyz + 0.5) * vd / bs), vec3f(0.0), p.skip.xyz - 1.0);
    let occ = textureLoad(occupancy, vec2i(i32(b.x), i32(b.y + b.z * p.skip.y)), 0).r;
    let ext = p.half_extent.xyz * 2.0;
    let lo = (b * bs / vd - 0.5) * ext;
    let hi = (min((b + 1.0) * bs, vd) / vd - 0.5) * ext;
    let d = safe_dir(dir);
    let t = (select(lo, hi, d > vec3f(0.0)) - origin) / d;
    return vec2f(min(min(t.x, t.y), t.z), select(0.0, 1.0, occ < 0.5));
}

// Empty-space skipping along one ray: the occupancy is read once per brick
// (when a sample passes `recheck`, the exit of the last occupied brick).
struct Skipper {
    recheck: f32,
};

// The next sample index for sample k at t (`pos`): k itself when it must be
// taken, else the first index past the empty brick holding it.
fn next_sample(sk: ptr<function, Skipper>, k: u32, t: f32, origin: vec3f, dir: vec3f, pos: vec3f, t0: f32, j: f32) -> u32 {
    if (!SKIP || p.skip.w < 0.5 || t < (*sk).recheck) {
        return k;
    }
    let b = brick_at(origin, dir, pos);
    if (b.y < 0.5) {
        (*sk).recheck = b.x;
        return k;
    }
    return max(u32(max(ceil((b.x - t0) / p.forward.w - j), 0.0)), k + 1u);
}

// The kept part of [a0, b0] of the ray: inside the crop box and on the
// kept side of every clip plane (the CPU twin is Clip::interval).
fn clip_interval(o: vec3f, dir: vec3f, a0: f32, b0: f32) -> vec2f {
    var a = a0;
    var b = b0;
    if (!CLIP) {
        return vec2f(a, b);
    }
    if (p.clip.y > 0.5) {
        let d = safe_dir(dir);
        let t1 = (p.crop_lo.xyz - o) / d;
        let t2 = (p.crop_hi.xyz - o) / d;
        let tn = min(t1, t2);
        let tf = max(t1, t2);
        a = max(a, max(max(tn.x, tn.y), tn.z));
        b = min(b, min(min(tf.x, tf.y), tf.z));
    }
    let planes = u32(p.clip.x);
    for (var i = 0u; i < planes; i++) {
        let pl = p.planes[i];
        let f0 = dot(pl.xyz, o) - pl.w;
        let fd = dot(pl.xyz, dir);
        if (abs(fd) < 1e-12) {
            if (f0 < 0.0) {
                b = a;
            }
        } else if (fd > 0.0) {
            a = max(a, -f0 / fd);
        } else {
            b = min(b, -f0 / fd);
        }
    }
    return vec2f(a, b);
}

// The sample indices [x, y) of the n samples t0 + (k + j) step in [a, b]
// (the CPU twin is mobivis_data::raycast::samples_in).
fn samples_in(t0: f32, step: f32, j: f32, n: u32, a: f32, b: f32) -> vec2u {
    let k0 = min(max(ceil((a - t0) / step - j), 0.0), f32(n));
    let k1 = clamp(floor((b - t0) / step - j) + 1.0, 0.0, f32(n));
    return vec2u(u32(k0), max(u32(k1), u32(k0)));
}

// Direction components kept away from zero by 1e-8 (branchless: a
// dynamically indexed loop costs software rasterizers a spill per lane).
fn safe_dir(d: vec3f) -> vec3f {
    let tiny = select(vec3f(1e-8), vec3f(-1e-8), d < vec3f(0.0));
    return select(d, tiny, abs(d) < vec3f(1e-8));
}

@fragment
fn fs_main(@builtin(position) frag: vec4f) -> @location(0) vec4f {
    let pix = floor(frag.xy);
    let size = vec2f(p.right.w, p.up.w);
    let ndc = vec2f((pix.x + 0.5) / size.x * 2.0 - 1.0, 1.0 - (pix.y + 0.5) / size.y * 2.0);
    // Branchless (Mesa's lavapipe compiles a shader variant per value of a
    // uniform that decides a branch): orthographic rays start on the image
    // plane, perspective ones at the eye.
    let ortho = p.eye.w > 0.5;
    let offset = p.right.xyz * ndc.x + p.up.xyz * ndc.y;
    let origin = select(p.eye.xyz, p.eye.xyz + offset, ortho);
    let dir = select(normalize(p.forward.xyz + offset), p.forward.xyz, ortho);
    // Opaque geometry: its colour behind the volume, its depth ends the ray.
    var bg = vec3f(0.0);
    var t_geom = 3.0e38;
    if (BACKDROP) {
        let bs = vec2f(textureDimensions(backdrop_depth));
        let bt = vec2i(min(floor((pix + 0.5) * bs / size), bs - 1.0));
        bg = textureLoad(backdrop_color, bt, 0).rgb;
        let z = textureLoad(backdrop_depth, bt, 0).r;
        if (z < 3.0e38) {
            t_geom = z / max(dot(dir, p.forward.xyz), 1e-6);
        }
    }
    let d = safe_dir(dir);
    let t1 = (-p.half_extent.xyz - origin) / d;
    let t2 = (p.half_extent.xyz - origin) / d;
    let tmin = min(t1, t2);
    let tmax = max(t1, t2);
    let t_near = max(max(tmin.x, tmin.y), tmin.z);
    let t_far = min(min(tmax.x, tmax.y), tmax.z);
    let t0 = max(t_near, 0.0);
    let miss = vec4f(bg, 1.0);
    if (t_far <= t0) {
        return miss;
    }
    let step = p.forward.w;
    let n = min(u32(max(floor((t_far - t0) / step + 0.5), 0.0)), p.flags.w);
    if (n == 0u) {
        return miss;
    }
    let hashed = f32(pcg(u32(pix.x) ^ pcg(u32(pix.y))) >> 8u) / 16777216.0;
    let j = fract(select(0.5, hashed, p.flags.y != 0u) + p.clip.w);
    let ab = clip_interval(origin, dir, t0, min(t_far, t_geom));
    let kr = samples_in(t0, step, j, n, ab.x, ab.y);
    let mode = MODE;
    if (mode == 0u) {
        var c = vec3f(0.0);
        var a = 0.0;
        var sk = Skipper(-1.0);
        // Texture coordinates along the ray, tc(t) = tc0 + tcd · t, and the
        // table coordinate of a texel, u = texel · ua + ub.
        let tc0 = (origin * p.inv_extent.xyz + 0.5) * tc_scale();
        let tcd = dir * p.inv_extent.xyz * tc_scale();
        let cf = closed_form();
        let gc = grad_consts();
        let ua = p.value.x * p.value.w;
        let ub = (p.value.y - p.value.z) * p.value.w;
        for (var k = kr.x; k < kr.y;) {
            let t = t0 + (f32(k) + j) * step;
            let pos = origin + dir * t;
            let kn = next_sample(&sk, k, t, origin, dir, pos, t0, j);
            if (kn != k) {
                k = kn;
                continue;
            }
            k++;
            let u = sample_scaled(tc0 + tcd * t) * ua + ub;
            // A 2D function reads its table at the gradient magnitude (the
            // gradient then also shades).
            var g = vec3f(0.0);
            if (TF2D || GRADOP) {
                g = gradient_at(gc, pos);
            }
            var e: vec4f;
            if (TF2D) {
                e = tf2d_at(u, length(g));
            } else if (ANALYTIC) {
                e = tf_closed_form(cf, u);
            } else {
                e = lut_at_u(u);
            }
            if (GRADOP) {
                e.a *= gradient_opacity(length(g));
            }
            if (!SHADE) {
                // Branchless: a transparent sample adds nothing.
                let w = (1.0 - a) * e.a;
                c += w * e.rgb;
                a += w;
                if (a >= 0.99) {
                    break;
                }
            } else if (e.a > 0.0) {
                if (!(TF2D || GRADOP)) {
                    g = gradient_at(gc, pos);
                }
                let rgb = shade_lit(gc, e.rgb, g, dir, pos);
                c += (1.0 - a) * e.a * rgb;
                a += (1.0 - a) * e.a;
                if (a >= 0.99) {
                    break;
                }
            }
        }
        return vec4f(min(c + (1.0 - a) * bg, vec3f(1.0)), 1.0);
    }
    if (mode == 4u) {
        var sk = Skipper(-1.0);
        for (var k = kr.x; k < kr.y;) {
            let t = t0 + (f32(k) + j) * step;
            let kn = next_sample(&sk, k, t, origin, dir, origin + dir * t, t0, j);
            if (kn != k) {
                k = kn;
                continue;
            }
            if (value_at(origin + dir * t) >= p.window.z) {
                var b = t;
                if (k > kr.x) {
                    var lo = t - step;
                    for (var i = 0; i < 8; i++) {
                        let m = 0.5 * (lo + b);
                        if (value_at(origin + dir * m) >= p.window.z) {
                            b = m;
                        } else {
                            lo = m;
                        }
                    }
                }
                let rgb = shade(p.iso_color.rgb, origin + dir * b, dir);
                return vec4f(min(rgb, vec3f(1.0)), 1.0);
            }
            k++;
        }
        return miss;
    }
    if (kr.y <= kr.x) {
        return miss;
    }
    var acc = 0.0;
    if (mode == 1u) {
        acc = -3.0e38;
    } else if (mode == 2u) {
        acc = 3.0e38;
    }
    // MinIP: the minimum between the first and the last sample inside the
    // object (at or above window.z); `run` holds the samples since the last
    // one inside (the CPU twin's rule).
    var run = 3.0e38;
    var inside = false;
    for (var k = kr.x; k < kr.y; k++) {
        let v = value_at(origin + dir * (t0 + (f32(k) + j) * step));
        if (mode == 1u) {
            acc = max(acc, v);
        } else if (mode == 2u) {
            if (v >= p.window.z) {
                acc = min(acc, min(run, v));
                run = 3.0e38;
                inside = true;
            } else if (inside) {
                run = min(run, v);
            }
        } else {
            acc += v;
        }
    }
    if (mode == 2u && !inside) {
        return miss;
    }
    if (mode == 3u) {
        acc /= f32(kr.y - kr.x);
    }
    return vec4f(vec3f(window(acc)), 1.0);
}
