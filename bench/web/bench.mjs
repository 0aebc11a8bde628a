// `bench/web`: the viewer in headless Chromium on the CT at 512², per
// backend (WebGPU, WebGL2): first-frame time, interactive and still frame
// times from the page's own timing (recording to `onSubmittedWorkDone`),
// samples per frame, wasm size and JS heap; beside it the native GL run of
// the same view (`mobivis bench volume --drag`, from run.sh) and the floor,
// a hand-written WebGL2 ray march of the same samples (floor.js). Writes
// the bench JSON of DESIGN.md. Usage: node bench.mjs SITE_URL OUT.json
// NATIVE.json WASM_FILE.
import { readFileSync, statSync, writeFileSync } from 'node:fs';
import { gzipSync } from 'node:zlib';
import { chromium } from '../../tests/browser/node_modules/playwright-core/index.mjs';

const [site, out, nativeJson, wasmFile] = process.argv.slice(2);
const drags = Number(process.env.BENCH_DRAGS || 3);
const backends = (process.env.MOBIVIS_WEB_BACKENDS || 'webgpu,webgl2').split(',');
const pct = (v, p) => {
  if (!v.length) return null;
  const s = [...v].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.floor(p * (s.length - 1) + 0.5))];
};
const round = (v, k = 2) => (v == null ? null : Math.round(v * 10 ** k) / 10 ** k);

const common = ['--no-sandbox', '--disable-dev-shm-usage', '--disable-background-networking', '--disable-component-update',
  '--disable-sync', '--no-first-run', '--enable-precise-memory-info'];
const launch = (flags) => chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: [...common, ...flags] });
// SwiftShader under both APIs (what the browser tests use).
const SWIFTSHADER = ['--enable-unsafe-webgpu', '--use-angle=swiftshader', '--enable-features=Vulkan', '--use-vulkan=swiftshader'];
// Chromium on Mesa: ANGLE over the system's EGL gives WebGL2 on llvmpipe
// (WebGPU stays on SwiftShader whatever the flags: Dawn brings its own).
const MESA = ['--use-gl=angle', '--use-angle=gl-egl', '--ignore-gpu-blocklist'];

async function ready(page, what) {
  await page.waitForFunction(() => window.mobivisReady === true || window.mobivisError, null, { timeout: 300000 });
  const e = await page.evaluate(() => window.mobivisError);
  if (e) throw new Error(`${what}: ${e}`);
}

async function drag(page) {
  const box = await page.locator('#local').boundingBox();
  const [x, y] = [box.x + box.width / 2, box.y + box.height / 2];
  await page.mouse.move(x, y);
  await page.mouse.down();
  for (let i = 1; i <= 60; i++) {
    await page.mouse.move(x - i * 4, y + Math.sin(i / 9) * 20);
    await page.waitForTimeout(25);
  }
  await page.mouse.up();
}

const wasmBytes = statSync(wasmFile).size;
const wasmGzip = gzipSync(readFileSync(wasmFile), { level: 9 }).length;
const runs = [];
let rays = null;

// One backend's run in `browser`: the CT's first, interactive and still
// frames, and the 256³ first frame.
async function measure(browser, backend, name) {
  const page = await browser.newPage({ viewport: { width: 1000, height: 720 } });
  await page.goto(`${site}index.html?volume=cranium_ct.nhdr&size=512x512&backend=${backend}`);
  await ready(page, name);
  const first = await page.evaluate(() => window.mobivis.first_frame_ms);
  const final = await page.evaluate(() => performance.now());
  for (let i = 0; i < drags; i++) {
    await drag(page);
    await ready(page, `${name} drag ${i}`);
  }
  const b = await page.evaluate(() => window.mobivisBench());
  rays = rays || b.rays;
  const heap = await page.evaluate(() => (performance.memory ? performance.memory.usedJSHeapSize : null));
  // The driver under the page's WebGL2 (its WebGPU is on SwiftShader in every configuration tried).
  const renderer = await page.evaluate(() => {
    const gl = document.createElement('canvas').getContext('webgl2');
    const e = gl && gl.getExtension('WEBGL_debug_renderer_info');
    return e ? gl.getParameter(e.UNMASKED_RENDERER_WEBGL) : null;
  });
  const inter = b.times.filter((t) => t.interactive).map((t) => t.ms);
  const still = b.times.filter((t) => !t.interactive && t.width === 512).map((t) => t.ms);
  // A 256³ volume: from opening the page to its first frame, on loopback.
  await page.goto(`${site}index.html?volume=phantom256.nhdr&size=512x512&backend=${backend}`);
  await page.waitForFunction(() => window.mobivis && window.mobivis.first_frame_ms != null, null, { timeout: 120000 });
  const first256 = await page.evaluate(() => window.mobivis.first_frame_ms);
  runs.push({
    name,
    ms_p50: round(pct(still, 0.5)),
    ms_p95: round(pct(still, 0.95)),
    frames: still.length,
    interactive_ms_p50: round(pct(inter, 0.5)),
    interactive_ms_p95: round(pct(inter, 0.95)),
    interactive_frames: inter.length,
    first_frame_ms: round(first, 0),
    final_frame_ms: round(final, 0),
    first_frame_256_ms: round(first256, 0),
    samples_per_frame: b.samples_per_frame,
    ns_per_sample_still: round((pct(still, 0.5) * 1e6) / b.samples_per_frame, 3),
    wasm_bytes: wasmBytes,
    wasm_gzip_bytes: wasmGzip,
    js_heap_bytes: heap,
    wasm_memory_bytes: b.wasm_memory_bytes,
    webgl_renderer: renderer,
  });
  await page.close();
}

// The floor in `browser`: the same rays and samples, marched naively (WebGL2).
async function floor(browser, name) {
  const page = await browser.newPage();
  await page.goto(`${site}floor.html`);
  const f = await page.evaluate(([r]) => window.floorBench(r, 'cranium_ct.nhdr', 20), [rays]);
  const ms = f.ms.slice(2);
  runs.push({
    name,
    ms_p50: round(pct(ms, 0.5)),
    ms_p95: round(pct(ms, 0.95)),
    frames: ms.length,
    samples_per_frame: f.samples,
    ns_per_sample: round((pct(ms, 0.5) * 1e6) / f.samples, 3),
    webgl_renderer: f.renderer,
  });
  await page.close();
}

let browser = await launch(SWIFTSHADER);
try {
  for (const backend of backends) await measure(browser, backend, `web/${backend}`);
  await floor(browser, 'web/floor');
} finally {
  await browser.close();
}
if (process.env.MOBIVIS_WEB_MESA !== '0') {
  browser = await launch(MESA);
  try {
    await measure(browser, 'webgl2', 'web/webgl2-mesa');
    await floor(browser, 'web/floor-mesa');
  } catch (e) {
    console.log(`Chromium on Mesa (ANGLE over EGL): ${e.message}`);
  } finally {
    await browser.close();
  }
}
// The native GL run of the same view, on this machine (llvmpipe).
const native = JSON.parse(readFileSync(nativeJson, 'utf8'));
const by = (n) => native.runs.find((r) => r.name === n) || {};
const ni = by('mobivis/interactive'), ns = by('mobivis/still');
const full = runs.find((r) => r.samples_per_frame && r.name.startsWith('web/webg'));
runs.splice(backends.length, 0, {
  name: 'native/gl',
  ms_p50: round(ns.ms_p50),
  ms_p95: round(ns.ms_p95),
  frames: ns.passes ?? ns.frames ?? null,
  interactive_ms_p50: round(ni.ms_p50),
  interactive_ms_p95: round(ni.ms_p95),
  // The same view as the page's (512², the default camera, half-voxel steps).
  samples_per_frame: full ? full.samples_per_frame : null,
  ns_per_sample_still: full ? round((ns.ms_p50 * 1e6) / full.samples_per_frame, 3) : null,
  adapter: native.adapter && native.adapter.name,
});
for (const r of runs.filter((x) => x.name.startsWith('web/webg'))) {
  const f = runs.find((x) => x.name === (r.name.endsWith('-mesa') ? 'web/floor-mesa' : 'web/floor'));
  if (!f) continue;
  r.interactive_vs_floor = round(r.interactive_ms_p50 / f.ms_p50, 3);
  r.still_per_sample_vs_floor = round(r.ns_per_sample_still / f.ns_per_sample, 3);
}
const json = { bench: 'web', adapter: { name: 'Chromium (SwiftShader)', backend: 'webgpu, webgl2', tier: 'full' }, input: 'cranium_ct, 512x512, ct-bone', runs };
writeFileSync(out, JSON.stringify(json, null, 2));
console.log('| run | still ms p50 / p95 | interactive ms p50 / p95 | first frame ms | 256³ first frame ms | samples/frame | ns/sample | vs floor (interactive, per sample) |');
console.log('|---|---|---|---|---|---|---|---|');
for (const r of runs) {
  console.log(`| ${r.name} | ${r.ms_p50} / ${r.ms_p95} | ${r.interactive_ms_p50 ?? '–'} / ${r.interactive_ms_p95 ?? '–'} | ${r.first_frame_ms ?? '–'} | ${r.first_frame_256_ms ?? '–'} | ${(r.samples_per_frame || 0).toExponential(3)} | ${r.ns_per_sample_still ?? r.ns_per_sample ?? '–'} | ${r.interactive_vs_floor ?? '–'}, ${r.still_per_sample_vs_floor ?? '–'} |`);
}
console.log(`wasm: ${wasmBytes} bytes, ${wasmGzip} gzipped; JS heap ${runs.filter((r) => r.js_heap_bytes).map((r) => `${r.name} ${(r.js_heap_bytes / 1e6).toFixed(1)} MB`).join(', ')}`);
console.log(`wrote ${out}`);
