// The floor of `bench/web`: a minimal hand-written WebGL2 ray march — no
// empty-space skipping, no early ray termination, no shading, no transfer
// -function table: one trilinear fetch, a ramp and front-to-back blending
// per sample — over the same rays and samples as the viewer's frame (its
// `ray_setup`: eye, basis, step, box). What a naive renderer costs in this
// browser: mobivis should do less work per frame than this.
'use strict';

const VS = `#version 300 es
void main() {
  vec2 uv = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(uv * 2.0 - 1.0, 0.0, 1.0);
}`;

const FS = `#version 300 es
precision highp float;
precision highp sampler3D;
uniform sampler3D vol;
uniform vec3 eye, fwd, right, up, halfExtent;
uniform float stepLen;
uniform vec2 size;
uniform bool ortho;
out vec4 color;
void main() {
  float nx = gl_FragCoord.x / size.x * 2.0 - 1.0;
  float ny = gl_FragCoord.y / size.y * 2.0 - 1.0;
  vec3 o = ortho ? eye + right * nx + up * ny : eye;
  vec3 d = ortho ? fwd : normalize(fwd + right * nx + up * ny);
  vec3 inv = 1.0 / d;
  vec3 t1 = (-halfExtent - o) * inv, t2 = (halfExtent - o) * inv;
  vec3 lo = min(t1, t2), hi = max(t1, t2);
  float t0 = max(max(max(lo.x, lo.y), lo.z), 0.0);
  float tf = min(min(hi.x, hi.y), hi.z);
  int n = int(floor(max(tf - t0, 0.0) / stepLen + 0.5));
  vec4 acc = vec4(0.0);
  for (int i = 0; i < n; i++) {
    vec3 p = o + d * (t0 + (float(i) + 0.5) * stepLen);
    float v = texture(vol, p / (2.0 * halfExtent) + 0.5).r;
    float a = clamp((v - 0.3) * 4.0, 0.0, 1.0) * 0.05;
    acc.rgb += (1.0 - acc.a) * a * vec3(v);
    acc.a += (1.0 - acc.a) * a;
  }
  color = acc;
}`;

// The samples the rays of `r` take (mobivis_render::count_samples, exactly).
function countSamples(r) {
  const [w, h] = r.size;
  const [hx, hy, hz] = r.half_extent;
  let total = 0;
  const o = [0, 0, 0], d = [0, 0, 0];
  for (let py = 0; py < h; py++) {
    const ny = 1 - ((py + 0.5) / h) * 2;
    for (let px = 0; px < w; px++) {
      const nx = ((px + 0.5) / w) * 2 - 1;
      for (let k = 0; k < 3; k++) {
        if (r.ortho) {
          o[k] = r.eye[k] + r.right[k] * nx + r.up[k] * ny;
          d[k] = r.forward[k];
        } else {
          o[k] = r.eye[k];
          d[k] = r.forward[k] + r.right[k] * nx + r.up[k] * ny;
        }
      }
      if (!r.ortho) {
        const l = Math.hypot(d[0], d[1], d[2]);
        for (let k = 0; k < 3; k++) d[k] /= l;
      }
      let t0 = -Infinity, t1 = Infinity;
      const half = [hx, hy, hz];
      for (let k = 0; k < 3; k++) {
        const dk = Math.abs(d[k]) < 1e-12 ? 1e-12 : d[k];
        const a = (-half[k] - o[k]) / dk, b = (half[k] - o[k]) / dk;
        t0 = Math.max(t0, Math.min(a, b));
        t1 = Math.min(t1, Math.max(a, b));
      }
      t0 = Math.max(t0, 0);
      if (t1 > t0) total += Math.max(0, Math.floor((t1 - t0) / r.step + 0.5));
    }
  }
  return total;
}

// A detached NRRD header's sizes and data file, and the int16 voxels normalized to 0…1.
async function loadNrrd(url) {
  const head = await (await fetch(url)).text();
  const field = (k) => (head.match(new RegExp(`^${k}:\\s*(.*)$`, 'm')) || [])[1];
  const dims = field('sizes').trim().split(/\s+/).map(Number);
  const file = new URL(field('data file').trim(), new URL(url, location.href));
  const raw = new Int16Array(await (await fetch(file)).arrayBuffer());
  let lo = Infinity, hi = -Infinity;
  for (const v of raw) {
    if (v < lo) lo = v;
    if (v > hi) hi = v;
  }
  const f = new Float32Array(raw.length);
  for (let i = 0; i < raw.length; i++) f[i] = (raw[i] - lo) / (hi - lo || 1);
  return { dims, voxels: f };
}

async function signalled(gl, sync) {
  for (;;) {
    const s = gl.clientWaitSync(sync, 0, 0);
    if (s === gl.ALREADY_SIGNALED || s === gl.CONDITION_SATISFIED) return;
    await new Promise((r) => setTimeout(r, 0));
  }
}

// Renders `frames` frames of the rays `r` through the volume at `url`;
// returns each frame's ms (draw to fence signalled) and the samples.
window.floorBench = async (r, url, frames) => {
  const canvas = document.getElementById('c');
  [canvas.width, canvas.height] = r.size;
  const gl = canvas.getContext('webgl2', { antialias: false, preserveDrawingBuffer: false });
  if (!gl) throw new Error('no WebGL2');
  const { dims, voxels } = await loadNrrd(url);
  const tex = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_3D, tex);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  gl.texImage3D(gl.TEXTURE_3D, 0, gl.R16F, dims[0], dims[1], dims[2], 0, gl.RED, gl.FLOAT, voxels);
  for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T, gl.TEXTURE_WRAP_R]) gl.texParameteri(gl.TEXTURE_3D, p, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
  gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
  const shader = (type, src) => {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  };
  const prog = gl.createProgram();
  gl.attachShader(prog, shader(gl.VERTEX_SHADER, VS));
  gl.attachShader(prog, shader(gl.FRAGMENT_SHADER, FS));
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(prog));
  gl.useProgram(prog);
  const u = (n) => gl.getUniformLocation(prog, n);
  gl.uniform3fv(u('eye'), r.eye);
  gl.uniform3fv(u('fwd'), r.forward);
  gl.uniform3fv(u('right'), r.right);
  gl.uniform3fv(u('up'), r.up);
  gl.uniform3fv(u('halfExtent'), r.half_extent);
  gl.uniform1f(u('stepLen'), r.step);
  gl.uniform2fv(u('size'), r.size);
  gl.uniform1i(u('ortho'), r.ortho ? 1 : 0);
  gl.uniform1i(u('vol'), 0);
  gl.viewport(0, 0, r.size[0], r.size[1]);
  const ms = [];
  for (let i = 0; i < frames; i++) {
    const t0 = performance.now();
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    const sync = gl.fenceSync(gl.SYNC_GPU_COMMANDS_COMPLETE, 0);
    gl.flush();
    await signalled(gl, sync);
    gl.deleteSync(sync);
    ms.push(performance.now() - t0);
  }
  const info = gl.getExtension('WEBGL_debug_renderer_info');
  return { ms, samples: countSamples(r), renderer: gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER) };
};
