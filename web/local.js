// The local renderer: mobivis-render compiled to WebAssembly (pkg/, built
// by web/build.sh), ray casting on this device's GPU through WebGPU or
// WebGL2. It takes the same view messages as the remote renderer
// (remote.js) and answers the same way: `dataset`, `tf`, `frame` and
// `slice` messages to `onMessage` / `onSlice`.
'use strict';

// Loads the wasm package once: `base` is where pkg/ lies, `query` the
// token query every request of the served client carries.
let modulePromise = null;
export function loadPackage(base, query) {
  if (!modulePromise) {
    modulePromise = (async () => {
      const mod = await import(`${base}pkg/mobivis_web.js${query}`);
      const exports = await mod.default({ module_or_path: `${base}pkg/mobivis_web_bg.wasm${query}` });
      return { mod, memory: exports.memory };
    })();
    modulePromise.catch(() => {
      modulePromise = null;
    });
  }
  return modulePromise;
}

// Fetches `url` as bytes; a clear error names the URL and the status.
async function fetchBytes(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return new Uint8Array(await r.arrayBuffer());
}

export class LocalRenderer {
  // Opens the GPU of `canvas` (`backend`: webgpu, webgl2 or auto).
  static async open({ base, query, canvas, backend, onMessage, onSlice }) {
    const { mod, memory } = await loadPackage(base, query);
    const viewer = await mod.Viewer.create(canvas, backend);
    return new LocalRenderer(mod, memory, viewer, canvas, onMessage, onSlice);
  }

  constructor(mod, memory, viewer, canvas, onMessage, onSlice) {
    this.mod = mod;
    this.memory = memory; // the wasm instance's memory (its size is the bench's)
    this.viewer = viewer;
    this.kind = viewer.backend;
    this.canvas = canvas;
    this.onMessage = onMessage;
    this.onSlice = onSlice;
    this.busy = false;
    this.stopped = false;
    this.loaded = false;
    this.final = false;
    this.frames = 0;
    this.times = []; // {ms, interactive, width, height}
    this.onFrameDone = null; // (status) => void, the hybrid policy's hook
    this.probing = 0; // interactive frames still to render for a probe
    this.probed = null; // resolves the probe's promise
    const tick = () => {
      if (this.stopped) return;
      this.tick();
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  stop() {
    this.stopped = true;
  }

  // Reads a volume from `files` ([{name, bytes}]).
  load(files) {
    const msg = JSON.parse(this.viewer.load(files.map((f) => f.name), files.map((f) => f.bytes)));
    this.loaded = true;
    this.final = false;
    this.onMessage(msg);
    return msg;
  }

  // Fetches the volume at `url` (relative to the page or absolute) and
  // loads it: a baked `.mvol` folder's manifest and texels, a detached
  // header's data file beside it.
  async loadUrl(url, query = '') {
    const clean = url.replace(/\/+$/, '');
    const name = clean.split('/').pop();
    if (/\.mvol$/i.test(clean)) {
      const [m, t] = await Promise.all([
        fetchBytes(`${clean}/manifest.json${query}`),
        fetchBytes(`${clean}/texels.ktx2${query}`),
      ]);
      return this.load([
        { name: `${name}/manifest.json`, bytes: m },
        { name: `${name}/texels.ktx2`, bytes: t },
      ]);
    }
    const head = await fetchBytes(`${clean}${query}`);
    const files = [{ name, bytes: head }];
    const dir = clean.slice(0, clean.length - name.length);
    for (const c of JSON.parse(this.mod.companion_files(name, head))) {
      files.push({ name: c, bytes: await fetchBytes(`${dir}${c}${query}`) });
    }
    return this.load(files);
  }

  // Sends one view message; the answers (a preset's points, a slice) come
  // back through the callbacks.
  send(msg) {
    if (msg.type === 'ack' || msg.type === 'dataset') return;
    if (msg.type === 'slice' && !this.loaded) return;
    const answers = JSON.parse(this.viewer.input(JSON.stringify(msg)));
    if (msg.type !== 'slice') this.final = false;
    for (const a of answers) {
      if (a.type === 'slice') {
        const img = new ImageData(new Uint8ClampedArray(this.viewer.slice_pixels()), a.width, a.height);
        this.onSlice(a, img);
      } else {
        this.onMessage(a);
      }
    }
  }

  // One turn of the frame loop: the next planned frame, timed from its
  // recording to the GPU's `onSubmittedWorkDone`.
  tick() {
    if (this.busy || !this.loaded) return;
    const [w, h] = this.viewer.frame_size();
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    const t0 = performance.now();
    let status;
    try {
      status = this.viewer.frame();
    } catch (e) {
      this.onMessage({ type: 'error', code: 'gpu', message: String(e.message || e) });
      return;
    }
    if (!status) {
      if (!this.final && this.probing === 0 && this.viewer.is_final()) {
        this.final = true;
        this.onMessage({ type: 'final' });
      }
      return;
    }
    const m = JSON.parse(status);
    this.busy = true;
    this.viewer
      .done()
      .then(() => {
        const ms = performance.now() - t0;
        this.viewer.report(ms);
        this.frames += 1;
        m.render_ms = ms;
        this.times.push({ ms, interactive: m.interactive, width: m.width, height: m.height });
        if (this.times.length > 2000) this.times.shift();
        this.onMessage(m);
        if (this.onFrameDone) this.onFrameDone(m);
        if (this.probing > 0) {
          this.probing -= 1;
          if (this.probing > 0) this.viewer.probe();
          else if (this.probed) this.probed();
        }
      })
      .catch((e) => this.onMessage({ type: 'error', code: 'gpu', message: String(e.message || e) }))
      .finally(() => {
        this.busy = false;
      });
  }

  // The shown frame as a PNG data URL, read back from the render target.
  async snapshot() {
    const png = await this.viewer.snapshot();
    let bin = '';
    for (let i = 0; i < png.length; i += 0x8000) bin += String.fromCharCode.apply(null, png.subarray(i, i + 0x8000));
    return `data:image/png;base64,${btoa(bin)}`;
  }

  // Renders `n` interactive frames of the current view (as a drag would)
  // and resolves when they are done: what the hybrid policy measures.
  probe(n) {
    return new Promise((resolve) => {
      this.probing = n;
      this.probed = resolve;
      this.final = false;
      this.viewer.probe();
    });
  }

  // What a benchmark reads: the frames' own times, the samples of a full
  // frame, the rays, the memory.
  bench() {
    return {
      times: this.times.slice(),
      samples_per_frame: this.viewer.samples_per_frame(),
      rays: JSON.parse(this.viewer.ray_setup()),
      wasm_memory_bytes: this.memory ? this.memory.buffer.byteLength : null,
    };
  }

  // The transfer-function presets' names.
  presets() {
    return JSON.parse(this.mod.presets());
  }

  // The hybrid policy's decision in `situation` ({server, target_ms, forced}).
  decide(situation) {
    return JSON.parse(this.viewer.decide(JSON.stringify(situation)));
  }
}
