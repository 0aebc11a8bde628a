// Headless Chromium test of the viewer rendering on the page's own GPU
// (mobivis-web in WebAssembly), for WebGPU and for WebGL2 each:
//  - the static viewer (no server) loads the CT and a baked .mvol of it
//    from `volume=URL`, renders each case of CASES and reads the final
//    frame back (window.mobivisSnapshot); it must match the CPU reference
//    of the same view (PSNR, or RMS for the exact-mode MIP);
//  - a scripted drag changes the frame, a transfer-function edit changes it;
//  - served by `mobivis serve --web`: a forced switch local → remote →
//    local keeps the view (the images agree);
//  - the hybrid policy: an unreachable interaction target goes remote and
//    says why, a reachable one stays local.
// Usage: node web.mjs STATIC_URL SERVED_URL CASES.json [SCREENSHOT.png]
// (web.sh prepares them). Chromium is Debian's (CHROMIUM), never a
// downloaded one; SwiftShader renders both APIs.
import { readFileSync, writeFileSync } from 'node:fs';
import { chromium } from 'playwright-core';
import { decodePng, fromDataUrl, psnr, rms } from './png.mjs';

const [staticUrl, servedUrl, casesFile, screenshot] = process.argv.slice(2);
if (!casesFile) {
  console.error('usage: node web.mjs STATIC_URL SERVED_URL CASES.json [SCREENSHOT.png]');
  process.exit(2);
}
const cases = JSON.parse(readFileSync(casesFile, 'utf8'));
const backends = (process.env.MOBIVIS_WEB_BACKENDS || 'webgpu,webgl2').split(',');
const failures = [];
const check = (ok, what) => {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures.push(what);
};

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: [
    '--no-sandbox',
    '--disable-dev-shm-usage',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
    '--no-first-run',
    // WebGPU, and presenting it to a canvas, on SwiftShader (../shared/notes/browser.md).
    '--enable-unsafe-webgpu',
    '--use-angle=swiftshader',
    '--enable-features=Vulkan',
    '--use-vulkan=swiftshader',
  ],
});

async function open(page, url, what) {
  const errors = [];
  page.removeAllListeners('pageerror');
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(url);
  await ready(page, what, errors);
  return errors;
}

// Waits for the final frame of the current view (or the page's error).
async function ready(page, what, errors = []) {
  const t0 = Date.now();
  await page
    .waitForFunction(() => window.mobivisReady === true || window.mobivisError, null, { timeout: 240000 })
    .catch(() => {});
  const st = await page.evaluate(() => ({ ready: window.mobivisReady, error: window.mobivisError, backend: window.mobivisBackend, status: document.getElementById('status').textContent }));
  if (!st.ready) throw new Error(`${what}: no final frame (${JSON.stringify(st)}; page errors: ${errors.join('; ')})`);
  return { ...st, ms: Date.now() - t0 };
}

// Waits for the page to leave the ready state (a new view is being rendered), then for its final frame.
async function rerender(page, what, act) {
  await act();
  await page.waitForFunction(() => window.mobivisReady === false || window.mobivisError, null, { timeout: 20000 }).catch(() => {});
  return ready(page, what);
}

const snapshot = async (page) => fromDataUrl(await page.evaluate(() => window.mobivisSnapshot()));

async function drag(page, selector, dx, dy) {
  const box = await page.locator(selector).boundingBox();
  const [x, y] = [box.x + box.width / 2, box.y + box.height / 2];
  await page.mouse.move(x, y);
  await page.mouse.down();
  for (let i = 1; i <= 10; i++) {
    await page.mouse.move(x + (dx * i) / 10, y + (dy * i) / 10);
    await page.waitForTimeout(40);
  }
  await page.mouse.up();
}

try {
  for (const backend of backends) {
    const page = await browser.newPage({ viewport: { width: 1000, height: 720 } });
    const log = [];
    page.on('console', (m) => m.type() === 'error' && log.push(m.text()));
    // --- every case against its CPU reference ---
    for (const c of cases) {
      const what = `${backend} ${c.name}`;
      try {
        const errors = await open(page, `${staticUrl}index.html?${c.query}&backend=${backend}`, what);
        const st = await ready(page, what, errors);
        check(st.backend === backend, `${what}: rendered by ${st.backend}`);
        const got = await snapshot(page);
        const want = decodePng(readFileSync(c.ref));
        if (c.metric === 'rms') {
          const r = rms(got, want);
          check(r <= c.max, `${what}: RMS ${r.toFixed(3)}/255 vs the CPU reference (≤ ${c.max})`);
        } else {
          const db = psnr(got, want);
          check(db >= c.min, `${what}: ${db.toFixed(1)} dB vs the CPU reference (≥ ${c.min})`);
        }
      } catch (e) {
        check(false, `${what}: ${e.message}`);
      }
    }
    // --- a file of this device, opened with the file picker (no URL, no server) ---
    if (backend === backends[0]) {
      const c = cases.find((x) => x.interact);
      const what = `${backend} file picker`;
      try {
        await page.goto(`${staticUrl}index.html?size=256x256&backend=${backend}`);
        await page.waitForFunction(() => window.mobivisBackend != null || window.mobivisError, null, { timeout: 60000 });
        await page.setInputFiles('#file', c.files);
        const st = await ready(page, what);
        const db = psnr(await snapshot(page), decodePng(readFileSync(c.ref)));
        check(st.backend === backend && db >= c.min, `${what}: the picked files render as the URL does (${db.toFixed(1)} dB vs the CPU reference)`);
      } catch (e) {
        check(false, `${what}: ${e.message}`);
      }
    }
    // --- a drag and a transfer-function edit change the frame ---
    try {
      const base = cases.find((c) => c.interact);
      const what = `${backend} interaction`;
      await open(page, `${staticUrl}index.html?${base.query}&backend=${backend}`, what);
      const before = await snapshot(page);
      await rerender(page, `${what}: drag`, () => drag(page, '#local', -150, 20));
      const dragged = await snapshot(page);
      const d1 = psnr(before, dragged);
      check(d1 < 30, `${what}: a drag changes the frame (${d1.toFixed(1)} dB to the one before)`);
      const tf = await page.locator('#tf').boundingBox();
      await rerender(page, `${what}: transfer function`, async () => {
        // A tap adds a point high at a fifth of the value range (fat and
        // skin, for the CT), dragged a little: those values turn opaque.
        const p = { x: tf.x + tf.width * 0.2, y: tf.y + tf.height * 0.04 };
        await page.mouse.move(p.x, p.y);
        await page.mouse.down();
        for (let i = 1; i <= 4; i++) {
          await page.mouse.move(p.x + (i * tf.width * 0.02) / 4, p.y);
          await page.waitForTimeout(40);
        }
        await page.mouse.up();
      });
      const edited = await snapshot(page);
      const d2 = psnr(dragged, edited);
      check(d2 < 30, `${what}: a transfer-function edit changes the frame (${d2.toFixed(1)} dB to the one before)`);
    } catch (e) {
      check(false, `${backend} interaction: ${e.message}`);
    }
    // --- a forced switch local → remote → local keeps the view ---
    const view = cases.find((c) => c.served).served;
    try {
      const what = `${backend} switch`;
      await open(page, `${servedUrl}&${view}&backend=${backend}`, `${what}: local`);
      const local = await snapshot(page);
      let st = await rerender(page, `${what}: remote`, () => page.selectOption('#backend', 'remote'));
      check(st.backend === 'remote', `${what}: the server renders after the switch (${st.backend})`);
      const remote = await snapshot(page);
      st = await rerender(page, `${what}: local again`, () => page.selectOption('#backend', backend));
      check(st.backend === backend, `${what}: ${backend} renders again (${st.backend})`);
      const again = await snapshot(page);
      const a = psnr(local, remote), b = psnr(local, again);
      check(a >= 35, `${what}: local and remote frames of the view agree (${a.toFixed(1)} dB)`);
      check(b >= 35, `${what}: the view is kept through local → remote → local (${b.toFixed(1)} dB)`);
    } catch (e) {
      check(false, `${backend} switch: ${e.message}`);
    }
    // --- the hybrid decision ---
    if (backend === backends[0]) {
      try {
        const what = 'hybrid';
        // A 5 ms interaction target (the protocol's least): no frame of this
        // software-rendered page reaches it, even at the lowest resolution.
        await page.goto(`${servedUrl}&${view}&backend=auto&target=5`);
        await page.waitForFunction(() => window.mobivisBackend === 'remote', null, { timeout: 240000 }).catch(() => {});
        await page.waitForTimeout(500);
        const st = await page.evaluate(() => ({ backend: window.mobivisBackend, status: document.getElementById('status').textContent, switches: window.mobivis.switches }));
        const why = st.switches.length ? st.switches[st.switches.length - 1].reason : '';
        check(st.backend === 'remote' && /target/.test(why), `${what}: an unreachable 5 ms target goes remote, saying why ('${why}')`);
        // A reachable target (1 s, the protocol's most) keeps rendering here, through a drag.
        await open(page, `${servedUrl}&${view}&backend=auto&target=1000`, `${what}: reachable`);
        await rerender(page, `${what}: drag`, () => drag(page, '#local', -100, 0));
        const kept = await page.evaluate(() => window.mobivisBackend);
        check(kept === 'webgpu' || kept === 'webgl2', `${what}: a reachable 1 s target stays local (${kept})`);
      } catch (e) {
        check(false, `hybrid: ${e.message}`);
      }
    }
    if (log.length) console.log(`${backend} console errors: ${log.slice(0, 5).join(' | ')}`);
    await page.close();
  }
  // --- the phone layout, for the README ---
  if (screenshot) {
    const phone = await browser.newPage({ viewport: { width: 390, height: 844 }, isMobile: true, hasTouch: true, deviceScaleFactor: 2 });
    const c = cases.find((x) => x.interact);
    await phone.goto(`${staticUrl}index.html?${c.query.replace(/&?size=[^&]*/, '')}&camera=30,10,0.9&backend=webgl2`);
    await ready(phone, 'phone layout');
    await phone.locator('#tab-tf').tap();
    await phone.waitForTimeout(500);
    writeFileSync(screenshot, await phone.screenshot());
    console.log(`wrote ${screenshot}`);
    await phone.close();
  }
} finally {
  await browser.close();
}
if (failures.length) {
  console.error(`web test: FAILED: ${failures.length} check(s):\n  ${failures.join('\n  ')}`);
  process.exit(1);
}
console.log('web test: ok');
