// Headless Chromium test of the `mobivis serve` browser client: the page
// loads, connects, shows a frame; a scripted drag on the 3D view changes
// the frame; a drag on the transfer-function editor changes it again; the
// MPR view shows a slice; then, given the server's pid, binary and data
// folder, the server is killed and started again on the same port: the page
// reconnects by itself and shows the same view. Usage: node browser.mjs URL
// [PID BIN DATA] (the URL the server printed). Uses the system Chromium
// (CHROMIUM, default /usr/bin/chromium): never a downloaded browser.
import { spawn } from 'node:child_process';
import { chromium } from 'playwright-core';

const url = process.argv[2];
const [serverPid, serverBin, serverData] = process.argv.slice(3);
let restarted = null; // the server started again, killed on the way out
if (!url) {
  console.error('usage: node browser.mjs http://ADDR/?token=TOKEN');
  process.exit(2);
}
const fail = (msg) => {
  console.error(`browser test: FAILED: ${msg}`);
  if (restarted) restarted.kill('SIGKILL');
  process.exit(1);
};

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: ['--no-sandbox', '--disable-dev-shm-usage'],
});
try {
  const page = await browser.newPage({ viewport: { width: 900, height: 600 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => m.type() === 'error' && errors.push(m.text()));

  // Sample the 3D view's pixels (every 8th pixel of every 8th row).
  const pixels = () =>
    page.evaluate(() => {
      const c = document.getElementById('frame');
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      const out = [];
      for (let y = 0; y < c.height; y += 8) for (let x = 0; x < c.width; x += 8) {
        const i = (y * c.width + x) * 4;
        out.push(d[i], d[i + 1], d[i + 2]);
      }
      return out;
    });
  // The fraction of sampled channels that changed by more than 16 of 255
  // (JPEG noise stays far below; an unchanged view gives 0).
  const changed = (a, b) => a.filter((v, i) => Math.abs(v - b[i]) > 16).length / a.length;
  const settle = async (after, what) => {
    await page
      .waitForFunction((f) => window.mobivis.frames > f && window.mobivis.last.converged, after, { timeout: 90000 })
      .catch(async () => {
        const st = await page.evaluate(() => ({ frames: window.mobivis.frames, last: window.mobivis.last, errors: window.mobivis.errors }));
        fail(`${what}: no converged frame after frame ${after}: ${JSON.stringify(st)}; page errors: ${errors.join('; ')}`);
      });
  };

  const t0 = Date.now();
  await page.goto(url);
  await page
    .waitForFunction(() => window.mobivis && window.mobivis.frames >= 1, null, { timeout: 60000 })
    .catch(() => fail('no frame within 60 s of loading the page'));
  console.log(`first frame ${Date.now() - t0} ms after navigation`);
  await settle(0, 'first still image');
  const first = await pixels();
  const lit = first.filter((v) => v > 20).length / first.length;
  if (lit < 0.01) fail(`the first frame is blank (${(lit * 100).toFixed(2)} % lit)`);

  // A scripted drag on the 3D view: 90 degrees of orbit.
  const box = await page.locator('#frame').boundingBox();
  let frames = await page.evaluate(() => window.mobivis.frames);
  const [cx, cy] = [box.x + box.width / 2, box.y + box.height / 2];
  await page.mouse.move(cx, cy);
  await page.mouse.down();
  for (let i = 1; i <= 15; i++) {
    await page.mouse.move(cx - i * 15, cy + i * 2);
    await page.waitForTimeout(30);
  }
  await page.mouse.up();
  await settle(frames, 'after the drag');
  const dragged = await pixels();
  const d1 = changed(first, dragged);
  console.log(`drag: ${(d1 * 100).toFixed(1)} % of the samples changed`);
  if (d1 < 0.02) fail(`the drag did not change the frame (${(d1 * 100).toFixed(2)} % changed)`);

  // The transfer-function editor: add a point high on the right (the dense
  // shell's values) and pull it to the floor — the shell turns clear.
  await page.locator('#tf').scrollIntoViewIfNeeded();
  const tfBox = await page.locator('#tf').boundingBox();
  frames = await page.evaluate(() => window.mobivis.frames);
  const pt = { x: tfBox.x + tfBox.width * 0.97, y: tfBox.y + tfBox.height * 0.05 };
  await page.mouse.move(pt.x, pt.y);
  await page.mouse.down();
  for (let i = 1; i <= 8; i++) {
    await page.mouse.move(pt.x, pt.y + (i * tfBox.height * 0.94) / 8);
    await page.waitForTimeout(30);
  }
  await page.mouse.up();
  await settle(frames, 'after the transfer-function edit');
  const edited = await pixels();
  const d2 = changed(dragged, edited);
  console.log(`transfer-function edit: ${(d2 * 100).toFixed(1)} % of the samples changed`);
  if (d2 < 0.02) fail(`the transfer-function edit did not change the frame (${(d2 * 100).toFixed(2)} % changed)`);

  await page
    .waitForFunction(() => window.mobivis.slices >= 1, null, { timeout: 30000 })
    .catch(() => fail('the MPR view got no slice'));

  // Cut the 3D view at the MPR slice (a clip plane through the middle).
  frames = await page.evaluate(() => window.mobivis.frames);
  await page.locator('#cut').scrollIntoViewIfNeeded();
  await page.locator('#cut').check();
  await settle(frames, 'after cutting at the slice');
  const cut = await pixels();
  const d3 = changed(edited, cut);
  console.log(`cut at the slice: ${(d3 * 100).toFixed(1)} % of the samples changed`);
  if (d3 < 0.02) fail(`cutting at the slice did not change the frame (${(d3 * 100).toFixed(2)} % changed)`);
  if (serverPid) {
    // The server dies mid-session (SIGKILL: no close frame, code 1006) and
    // comes back on the same port: the page reconnects and sends its view
    // again — the camera, the edited transfer function, the cut.
    const u = new URL(url);
    frames = await page.evaluate(() => window.mobivis.frames);
    const killedAt = Date.now();
    process.kill(Number(serverPid), 'SIGKILL');
    await page.waitForTimeout(300);
    restarted = spawn(serverBin, ['serve', '--data', serverData, '--bind', u.host, '--token', u.searchParams.get('token')], {
      stdio: 'ignore',
    });
    await page
      .waitForFunction(() => window.mobivis.reconnects >= 1, null, { timeout: 30000 })
      .catch(async () => fail(`no reconnect within 30 s of the kill: ${await page.locator('#status').innerText()}`));
    await settle(frames, 'after the reconnect');
    const back = Date.now() - killedAt;
    const restored = await pixels();
    const d4 = changed(cut, restored);
    console.log(`server killed and restarted: the page was back with a converged frame ${back} ms later, ${(d4 * 100).toFixed(2)} % of the samples changed`);
    if (d4 > 0.01) fail(`the view was not restored after the reconnect (${(d4 * 100).toFixed(2)} % changed)`);
    // The failed connection attempts while the server was down are expected.
    for (let i = errors.length - 1; i >= 0; i--) if (/WebSocket connection to .* failed/.test(errors[i])) errors.splice(i, 1);
  }
  const status = await page.locator('#status').innerText();
  console.log(`status line: ${status}`);
  if (!/fps/.test(status) || !/KB\/frame/.test(status) || !/latency/.test(status)) fail(`status line: '${status}'`);
  const st = await page.evaluate(() => window.mobivis);
  if (st.errors.length) fail(`server errors: ${JSON.stringify(st.errors)}`);
  if (errors.length) fail(`page errors: ${errors.join('; ')}`);
  console.log(`browser test: ok (${st.frames} frames, ${st.slices} slices, ${(st.bytes / st.frames / 1024).toFixed(1)} KB per frame)`);
} finally {
  await browser.close();
  if (restarted) restarted.kill('SIGKILL');
}
