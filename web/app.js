// mobivis viewer: one UI for three architectures. It drives a renderer —
// the render server over its WebSocket (remote.js) or mobivis-render in
// WebAssembly on this device's GPU (local.js) — through the same view
// messages (docs/remote-protocol.md), and in `auto` mode picks and
// re-picks between them (the hybrid policy, mobivis_data::hybrid).
// Opened from `mobivis serve` (the token is filled in) it has both; opened
// from a static folder only the local renderer, with a file picker and
// drag-and-drop (the data never leaves the device).
//
// The view is shareable: the query string holds it (volume, mode, preset,
// tf, view, camera, ortho, window, size, backend, plus target and
// dataset), with the CLI's meanings, and follows the user. When the frame
// for the current view is final the page sets `window.mobivisReady` and
// fires `mobivis-ready`; a failure sets `window.mobivisError`;
// `window.mobivisSnapshot()` gives the final frame as a PNG data URL at its
// own pixel size; `window.mobivisBackend` names what renders.
const $ = (id) => document.getElementById(id);
const rawToken = document.body.dataset.token || '';
const params = new URLSearchParams(location.search);
const token = rawToken && !rawToken.startsWith('{{') ? rawToken : params.get('token') || '';
// Served by `mobivis serve` (a server to stream from), or a static folder.
const served = token !== '';
const query = served ? `?token=${encodeURIComponent(token)}` : '';
const frameCanvas = $('frame');
const localCanvas = $('local');
const mprCanvas = $('mpr');
const tfCanvas = $('tf');
const statusLine = $('status');
const mctx = mprCanvas.getContext('2d');

// What tests and the status line read.
const stats = { frames: 0, slices: 0, bytes: 0, errors: [], last: null, latencies: [], connected: false, switches: [], reconnects: 0 };
window.mobivis = stats;
window.mobivisReady = false;
window.mobivisError = null;
window.mobivisBackend = null;

// ---- the view, from the query string ----
function numbers(s, n) {
  if (s == null) return null;
  const v = s.split(',').map(Number);
  return v.length >= n && v.every(Number.isFinite) ? v : null;
}
const url = {
  volume: params.get('volume'),
  dataset: params.get('dataset'),
  mode: params.get('mode') || 'composite',
  preset: params.get('preset'),
  tf: params.get('tf'),
  // `view=+x` typed into a URL reads as ' x' (a '+' is a space in a query).
  view: params.get('view') && params.get('view').replace(/^ /, '+'),
  camera: numbers(params.get('camera'), 2),
  ortho: params.get('ortho') === '1' || params.get('ortho') === 'true',
  window: numbers(params.get('window'), 2),
  size: (params.get('size') || '').match(/^(\d+)x(\d+)$/i),
  backend: params.get('backend') || 'auto',
  // The interaction target, ms (the protocol's 5…1000).
  target: Math.min(1000, Math.max(5, Number(params.get('target')) || 50)),
};
// Whether a served page can render on the device (a web build, data it may
// download); a static page always can.
const localAvailable = !served || document.body.dataset.local === '1';
// The dataset a served page shows first (the server fills it in).
const servedDataset = (document.body.dataset.dataset || '').startsWith('{{') ? '' : document.body.dataset.dataset || '';
const fixedSize = url.size ? [Number(url.size[1]), Number(url.size[2])] : null;
const exact = url.ortho && url.view != null && !fixedSize;
const defaultOrbit = (mode) => (['mip', 'minip', 'average'].includes(mode) ? [0, 0] : [30, 15]);
// The camera the user set (null: the mode's default, as the CLI has it).
let cam = url.camera
  ? { azimuth: url.camera[0], elevation: url.camera[1], distance: url.camera[2] || 1, pan: [0, 0] }
  : null;
let axisView = url.view;
let mode = url.mode;

// The latest view message of each kind: replayed when the renderer changes,
// so switching keeps the view, the transfer function and the clipping.
const viewMsgs = new Map();
let renderer = null;
let dataset = null; // the `dataset` message
let choosing = null; // the renderer change under way
let reason = '';
const frameTimes = [];

function notReady() {
  if (window.mobivisReady) window.mobivisReady = false;
}

function fail(message) {
  window.mobivisError = message;
  stats.errors.push({ code: 'client', message });
  setStatus(message, true);
}

// Sends a view message to the renderer (and remembers it for a switch);
// an unchanged message is not sent again (every sent one changes the frame).
function sendView(msg) {
  if (msg.type === 'slice') {
    // A slice is not a change of the 3D view.
    if (renderer) renderer.send(msg);
    return;
  }
  const key = msg.type;
  const text = JSON.stringify(msg);
  if (viewMsgs.has(key) && JSON.stringify(viewMsgs.get(key)) === text && msg.type !== 'dataset') return;
  viewMsgs.set(key, msg);
  if (msg.type === 'preset') viewMsgs.delete('tf');
  if (msg.type === 'tf') viewMsgs.delete('preset');
  notReady();
  if (renderer) {
    try {
      renderer.send(msg);
    } catch (e) {
      fail(String(e.message || e));
    }
  }
  scheduleUrl();
}

// Coalesce a burst of inputs into one message per animation frame.
const queued = new Map();
let scheduled = false;
function queue(kind, build) {
  queued.set(kind, build);
  if (scheduled) return;
  scheduled = true;
  requestAnimationFrame(() => {
    scheduled = false;
    for (const b of queued.values()) sendView(b());
    queued.clear();
  });
}

function cameraMsg() {
  const c = cam || { azimuth: defaultOrbit(mode)[0], elevation: defaultOrbit(mode)[1], distance: 1, pan: [0, 0] };
  const m = { type: 'camera', azimuth: c.azimuth, elevation: c.elevation, distance: c.distance, pan: c.pan.slice() };
  if (axisView) m.view = axisView;
  if (url.ortho) m.ortho = true;
  return m;
}

function frameSize() {
  if (fixedSize) return fixedSize;
  const r = $('view3d').getBoundingClientRect();
  const dpr = Math.min(window.devicePixelRatio || 1, 2);
  const w = Math.max(16, Math.round(r.width * dpr));
  const h = Math.max(16, Math.round(r.height * dpr));
  // The largest useful frame: 1920 on the long side.
  const s = Math.min(1, 1920 / Math.max(w, h));
  return [Math.max(16, Math.round(w * s)), Math.max(16, Math.round(h * s))];
}

function qualityMsg() {
  const [w, h] = frameSize();
  if (!exact) {
    frameCanvas.width = w;
    frameCanvas.height = h;
  }
  const m = { type: 'quality', width: Math.min(w, 4096), height: Math.min(h, 4096), target_ms: url.target };
  if (exact) m.exact = true;
  return m;
}

// The messages the URL asks for, before the first frame.
async function initialMessages() {
  sendView(qualityMsg());
  if (mode !== 'composite') sendView({ type: 'mode', mode });
  if (cam || axisView || url.ortho) sendView(cameraMsg());
  if (url.window) sendView({ type: 'window', lo: url.window[0], hi: url.window[1] });
  if (url.tf) {
    const r = await fetch(new URL(url.tf, location.href));
    if (!r.ok) throw new Error(`tf=${url.tf}: HTTP ${r.status}`);
    sendView({ type: 'tf', tf: await r.json() });
  } else if (url.preset) {
    sendView({ type: 'preset', name: url.preset });
  }
}

// Keeps the query string the view's (debounced).
let urlTimer = null;
function scheduleUrl() {
  clearTimeout(urlTimer);
  urlTimer = setTimeout(() => {
    const p = new URLSearchParams(location.search);
    const set = (k, v) => (v == null || v === '' ? p.delete(k) : p.set(k, v));
    set('mode', mode === 'composite' ? null : mode);
    const c = viewMsgs.get('camera');
    if (c && !axisView) set('camera', `${c.azimuth.toFixed(1)},${c.elevation.toFixed(1)},${c.distance.toFixed(3)}`);
    set('view', axisView);
    const w = viewMsgs.get('window');
    set('window', w ? `${w.lo},${w.hi}` : null);
    const pr = viewMsgs.get('preset');
    set('preset', pr ? pr.name : viewMsgs.has('tf') ? null : p.get('preset'));
    if (viewMsgs.has('tf')) p.delete('tf');
    history.replaceState(null, '', `${location.pathname}?${p.toString()}`);
  }, 300);
}

// ---- renderers ----
function showCanvas(local) {
  localCanvas.hidden = !local;
  frameCanvas.hidden = local;
}

function onMessage(m) {
  switch (m.type) {
    case 'hello':
      fillSelect($('dataset'), m.datasets.filter((d) => d.kind !== 'environment').map((d) => d.name), m.dataset);
      fillSelect($('preset'), ['(dataset default)'].concat(m.presets), '(dataset default)');
      break;
    case 'dataset':
      dataset = m;
      tfEditor.setDataset(m);
      if (!served) {
        // A static page shows what it loaded.
        fillSelect($('dataset'), [m.name], m.name);
        $('dataset').hidden = false;
      }
      if ([...$('dataset').options].some((o) => o.value === m.name)) $('dataset').value = m.name;
      document.body.classList.toggle('mesh', m.kind === 'mesh');
      if (m.kind === 'mesh') {
        mctx.clearRect(0, 0, mprCanvas.width, mprCanvas.height);
        $('sliceno').textContent = '';
        break;
      }
      $('iso').value = String(Math.round(((m.iso - m.range[0]) / Math.max(1e-9, m.range[1] - m.range[0])) * 1000));
      requestSlice();
      break;
    case 'tf':
      tfEditor.setTf(m.tf);
      break;
    case 'frame':
      // Milliseconds from the page's navigation to its first frame shown.
      if (stats.first_frame_ms == null) stats.first_frame_ms = performance.now();
      stats.frames += 1;
      stats.bytes += m.bytes || 0;
      stats.last = m;
      if (renderer && renderer.kind === 'remote') stats.latencies = renderer.stats.latencies;
      frameTimes.push(performance.now());
      while (frameTimes.length && performance.now() - frameTimes[0] > 1000) frameTimes.shift();
      showStatus(m);
      if (renderer && renderer.final) ready();
      break;
    case 'final':
      ready();
      break;
    case 'error':
      stats.errors.push(m);
      setStatus(`${renderer ? renderer.kind : ''}: ${m.code}: ${m.message}`, true);
      break;
  }
}

function ready() {
  if (window.mobivisReady || choosing) return;
  window.mobivisReady = true;
  window.dispatchEvent(new Event('mobivis-ready'));
}

function onSlice(m, img) {
  mprCanvas.width = m.width;
  mprCanvas.height = m.height;
  if (img instanceof ImageData) mctx.putImageData(img, 0, 0);
  else mctx.drawImage(img, 0, 0);
  $('sliceno').textContent = `${m.index + 1}/${m.count}`;
  stats.slices += 1;
}

// Reads the files the local renderer shows: the `volume` URL, a dropped
// or picked file, or (served) the catalog dataset's files.
async function loadLocal(r, source) {
  if (source.files) return r.load(source.files);
  if (source.url) return r.loadUrl(source.url);
  const list = await fetch(`api/files/${encodeURIComponent(source.dataset)}${query}`);
  if (!list.ok) throw new Error(`dataset '${source.dataset}': ${(await list.text()).trim()}`);
  const { files } = await list.json();
  const got = await Promise.all(
    files.map(async (f) => {
      const res = await fetch(`api/files/${encodeURIComponent(source.dataset)}/${f.split('/').map(encodeURIComponent).join('/')}${query}`);
      if (!res.ok) throw new Error(`${f}: HTTP ${res.status}`);
      return { name: f, bytes: new Uint8Array(await res.arrayBuffer()) };
    }),
  );
  return r.load(got);
}

// What the local renderer shows: a file or URL given, else the dataset.
let localSource = url.volume ? { url: url.volume } : null;
let hello = null;

function currentDataset() {
  if (!served || localSource) return null;
  return $('dataset').value || (dataset && dataset.name) || url.dataset || (hello && hello.dataset) || servedDataset || null;
}

// This page's session id, the same across reconnects: a proxy in front of
// several servers routes by it (deploy/nginx/mobivis.conf).
const sessionId = Math.random().toString(36).slice(2, 10) + Date.now().toString(36);

// Close codes after which another server (or this one, restarted) may take
// the session: it went away (1001, 1006), restarts (1012) or is overloaded
// (1013). After the others (an idle timeout, a GPU error, a slow client)
// the page stays disconnected.
const RECONNECT_CODES = [1001, 1006, 1012, 1013];

// Opens a new remote session and sends the view again (switchTo replays
// it), retrying with backoff for about half a minute.
async function reconnect(code) {
  for (let i = 0; i < 16; i++) {
    await new Promise((ok) => setTimeout(ok, Math.min(2000, 100 * 2 ** i)));
    if (renderer && renderer.kind !== 'remote') return; // the user switched meanwhile
    try {
      await switchTo('remote', `reconnected: the server went away (${code})`);
      stats.reconnects += 1;
      return;
    } catch (e) {
      setStatus(`the server went away (${code}): reconnecting (try ${i + 2})…`, true);
    }
  }
  setStatus(`the server is gone (${code}) — reload to reconnect`, true);
}

async function openRemote() {
  // Imported with the token: the server answers nothing without it.
  const { RemoteRenderer } = await import(`./remote.js${query}`);
  const r = new RemoteRenderer({
    token,
    session: sessionId,
    canvas: frameCanvas,
    onMessage,
    onSlice,
    onClose: (e) => {
      stats.connected = false;
      if (renderer !== r) return;
      if (RECONNECT_CODES.includes(e.code)) {
        setStatus(`the server went away (${e.code}): reconnecting…`, true);
        reconnect(e.code);
      } else {
        setStatus(`disconnected (${e.code}${e.reason ? ': ' + e.reason : ''}) — reload to reconnect`, true);
      }
    },
  });
  hello = await r.start();
  stats.connected = true;
  onMessage(hello);
  return r;
}

async function openLocal(backend) {
  const { LocalRenderer } = await import(`./local.js${query}`);
  const r = await LocalRenderer.open({ base: './', query, canvas: localCanvas, backend, onMessage, onSlice });
  if (served && !hello) {
    // The dataset list and presets come from the server even when it does not render.
    const res = await fetch(`api/datasets${query}`);
    if (res.ok) fillSelect($('dataset'), (await res.json()).filter((d) => d.kind !== 'environment').map((d) => d.name), url.dataset || servedDataset || null);
  }
  return r;
}

// Switches to `kind` (local backend or remote), keeping the view: the
// view messages are replayed, the dataset loaded.
async function switchTo(kind, why) {
  if (choosing) return choosing;
  choosing = (async () => {
    notReady();
    const old = renderer;
    renderer = null;
    if (old) old.stop();
    reason = why;
    let r;
    if (kind === 'remote') {
      if (!served) throw new Error('no server to render: this page was opened from a static folder');
      const name = currentDataset();
      r = await openRemote();
      if (name) {
        $('dataset').value = name;
        r.send({ type: 'dataset', name });
      }
    } else {
      r = await openLocal(kind === 'local' ? 'auto' : kind);
      const src = localSource || (currentDataset() ? { dataset: currentDataset() } : null);
      if (src) await loadLocal(r, src);
      r.onFrameDone = (m) => hybridCheck(r, m);
    }
    renderer = r;
    window.mobivisBackend = r.kind;
    stats.switches.push({ to: r.kind, reason: why });
    if (!served && r.presets) {
      fillSelect($('preset'), ['(dataset default)'].concat(r.presets()), viewMsgs.has('preset') ? viewMsgs.get('preset').name : '(dataset default)');
    }
    showCanvas(r.kind !== 'remote');
    for (const m of viewMsgs.values()) if (m.type !== 'dataset') r.send(m);
    $('backend').value = url.backend;
    setStatus(`${r.kind}: ${why}`, false);
    requestSlice();
  })();
  try {
    await choosing;
  } finally {
    choosing = null;
  }
}

// The hybrid policy after each local frame: too slow → the server.
function hybridCheck(r, m) {
  if (url.backend !== 'auto' || !served || r !== renderer || !m.interactive) return;
  const d = r.decide({ server: true, target_ms: url.target });
  if (d.renderer === 'remote') switchTo('remote', d.reason).catch((e) => fail(String(e.message || e)));
}

// Interactive frames the hybrid client renders to measure the device.
const PROBE_FRAMES = 6;

// The first choice: forced, else local where the device has a GPU and the
// dataset fits and it holds the interaction target, else the server.
async function choose() {
  await initialMessages();
  const b = url.backend;
  if (b === 'remote') return switchTo('remote', 'remote rendering, as asked');
  if (b === 'webgpu' || b === 'webgl2') return switchTo(b, `local rendering on ${b}, as asked`);
  if (!localAvailable) return switchTo('remote', 'this server offers no local rendering (no web build, or --remote-only): the server renders');
  try {
    await switchTo('local', 'local rendering');
  } catch (e) {
    if (!served) throw e;
    return switchTo('remote', `no local rendering here (${String(e.message || e)}): the server renders`);
  }
  if (served) {
    // Probe what interaction costs here: interactive frames of the view,
    // as a drag renders them, then the policy decides.
    setStatus(`${renderer.kind}: measuring interactive frames…`, false);
    if (renderer.loaded) await renderer.probe(PROBE_FRAMES);
    const d = renderer.decide({ server: true, target_ms: url.target });
    if (d.renderer === 'remote') return switchTo('remote', d.reason);
    reason = d.reason;
  } else {
    reason = 'local rendering (a static page: no server)';
  }
  setStatus(`${renderer.kind}: ${reason}`, false);
}

function showStatus(m) {
  const fps = frameTimes.length;
  const state = m.interactive ? 'interactive' : m.converged ? 'converged' : `refining ${m.pass + 1}`;
  const parts = [`${renderer ? renderer.kind : '?'}`, `${fps} fps`];
  if (renderer && renderer.kind === 'remote') {
    const lat = m.latency != null ? `${m.latency.toFixed(0)} ms` : '–';
    parts.push(`latency ${lat}`, `${((m.bytes || 0) / 1024).toFixed(1)} KB/frame`, `q${m.quality}`);
    parts.push(`render ${m.render_ms.toFixed(1)} + encode ${m.encode_ms.toFixed(1)} ms`);
  } else {
    parts.push(`frame ${m.render_ms.toFixed(1)} ms`);
  }
  parts.push(`${m.width}×${m.height}`, state, reason);
  setStatus(parts.join(' · '), false);
}

function setStatus(text, error) {
  statusLine.textContent = text;
  statusLine.className = error ? 'error' : '';
}

function fillSelect(sel, names, chosen) {
  sel.innerHTML = '';
  for (const n of names) {
    const o = document.createElement('option');
    o.value = n;
    o.textContent = n;
    sel.appendChild(o);
  }
  if (chosen != null) sel.value = chosen;
}

// ---- 3D view: orbit, zoom, pan (touch and mouse) ----
const pointers = new Map();
let gesture = null;

function ensureCam() {
  if (!cam) {
    const [az, el] = defaultOrbit(mode);
    cam = { azimuth: az, elevation: el, distance: 1, pan: [0, 0] };
  }
  return cam;
}

function sendCamera() {
  queue('camera', cameraMsg);
}

function interact(active) {
  if (renderer) renderer.send({ type: 'interact', active });
}

for (const canvas of [frameCanvas, localCanvas]) {
  canvas.addEventListener('contextmenu', (e) => e.preventDefault());
  canvas.addEventListener('pointerdown', (e) => {
    canvas.setPointerCapture(e.pointerId);
    pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
    if (pointers.size === 1) interact(true);
    gesture = pointers.size >= 2 ? 'pinch' : e.button === 2 || e.shiftKey ? 'pan' : 'orbit';
  });
  canvas.addEventListener('pointermove', (e) => {
    const p = pointers.get(e.pointerId);
    if (!p) return;
    const c = ensureCam();
    const r = canvas.getBoundingClientRect();
    if (gesture === 'pinch' && pointers.size >= 2) {
      const [a, b] = [...pointers.values()];
      const before = Math.hypot(a.x - b.x, a.y - b.y);
      const cx0 = (a.x + b.x) / 2, cy0 = (a.y + b.y) / 2;
      p.x = e.clientX;
      p.y = e.clientY;
      const [a2, b2] = [...pointers.values()];
      const after = Math.hypot(a2.x - b2.x, a2.y - b2.y);
      if (before > 1 && after > 1) c.distance = clamp(c.distance * (before / after), 0.05, 20);
      c.pan[0] = clamp(c.pan[0] + ((a2.x + b2.x) / 2 - cx0) / r.width, -2, 2);
      c.pan[1] = clamp(c.pan[1] + ((a2.y + b2.y) / 2 - cy0) / r.height, -2, 2);
    } else {
      const dx = e.clientX - p.x, dy = e.clientY - p.y;
      p.x = e.clientX;
      p.y = e.clientY;
      if (gesture === 'pan') {
        c.pan[0] = clamp(c.pan[0] + dx / r.width, -2, 2);
        c.pan[1] = clamp(c.pan[1] + dy / r.height, -2, 2);
      } else {
        // Orbiting leaves an axis view for the orbit.
        axisView = null;
        c.azimuth = (c.azimuth - dx * 0.4) % 360;
        c.elevation = clamp(c.elevation + dy * 0.4, -89, 89);
      }
    }
    sendCamera();
  });
  const release = (e) => {
    if (!pointers.delete(e.pointerId)) return;
    if (pointers.size === 0) {
      gesture = null;
      interact(false);
    } else if (pointers.size === 1) gesture = 'orbit';
  };
  canvas.addEventListener('pointerup', release);
  canvas.addEventListener('pointercancel', release);
  let wheelTimer = null;
  canvas.addEventListener(
    'wheel',
    (e) => {
      e.preventDefault();
      if (!wheelTimer) interact(true);
      clearTimeout(wheelTimer);
      wheelTimer = setTimeout(() => {
        wheelTimer = null;
        interact(false);
      }, 200);
      const c = ensureCam();
      c.distance = clamp(c.distance * Math.exp(e.deltaY * 0.001), 0.05, 20);
      sendCamera();
    },
    { passive: false },
  );
}
$('reset').addEventListener('click', () => {
  const [az, el] = defaultOrbit(mode);
  cam = { azimuth: az, elevation: el, distance: 1, pan: [0, 0] };
  axisView = null;
  sendCamera();
});

// ---- pickers ----
$('dataset').addEventListener('change', (e) => {
  localSource = null;
  // Clip planes, window and iso are in the old dataset's units.
  for (const k of ['clip', 'window', 'iso']) viewMsgs.delete(k);
  $('cut').checked = false;
  if (renderer && renderer.kind === 'remote') {
    sendView({ type: 'dataset', name: e.target.value });
    if (url.backend === 'auto' && localAvailable) choose().catch((err) => fail(String(err.message || err)));
  } else if (renderer) {
    notReady();
    loadLocal(renderer, { dataset: e.target.value })
      .then(() => {
        for (const m of viewMsgs.values()) renderer.send(m);
        if (url.backend === 'auto' && served) {
          const d = renderer.decide({ server: true, target_ms: url.target });
          if (d.renderer === 'remote') return switchTo('remote', d.reason);
        }
      })
      .catch((err) => fail(String(err.message || err)));
  }
});
$('mode').value = mode;
$('mode').addEventListener('change', (e) => {
  mode = e.target.value;
  sendView({ type: 'mode', mode });
  $('isolabel').style.display = mode === 'iso' ? '' : 'none';
});
$('isolabel').style.display = mode === 'iso' ? '' : 'none';
$('preset').addEventListener('change', (e) => {
  if (e.target.value === '(dataset default)') return;
  // The renderer answers with the preset's points (a `tf` message) for the editor.
  sendView({ type: 'preset', name: e.target.value });
});
$('iso').addEventListener('input', (e) => {
  if (!dataset) return;
  const [lo, hi] = dataset.range;
  queue('iso', () => ({ type: 'iso', value: lo + (hi - lo) * (e.target.value / 1000) }));
});
$('backend').value = url.backend;
$('backend').addEventListener('change', (e) => {
  url.backend = e.target.value;
  const b = url.backend;
  const p = new URLSearchParams(location.search);
  p.set('backend', b);
  history.replaceState(null, '', `${location.pathname}?${p.toString()}`);
  const go = b === 'auto' ? choose() : switchTo(b === 'remote' ? 'remote' : b, `${b === 'remote' ? 'remote' : 'local'} rendering, as asked`);
  go.catch((err) => fail(String(err.message || err)));
});
$('save').addEventListener('click', async () => {
  try {
    const a = document.createElement('a');
    a.href = await window.mobivisSnapshot();
    a.download = `${(dataset && dataset.name) || 'mobivis'}-${mode}.png`;
    a.click();
  } catch (e) {
    fail(`save image: ${e.message || e}`);
  }
});

// ---- a volume from this device: the file picker and drag-and-drop ----
async function openFiles(list) {
  const files = await Promise.all([...list].map(async (f) => ({ name: f.webkitRelativePath || f.name, bytes: new Uint8Array(await f.arrayBuffer()) })));
  if (!files.length) return;
  localSource = { files };
  for (const k of ['clip', 'window', 'iso']) viewMsgs.delete(k);
  if (!renderer || renderer.kind === 'remote') return switchTo(url.backend === 'remote' || url.backend === 'auto' ? 'local' : url.backend, 'a volume of this device: it renders here');
  notReady();
  await renderer.load(files);
  for (const m of viewMsgs.values()) renderer.send(m);
}
$('file').addEventListener('change', (e) => openFiles(e.target.files).catch((err) => fail(String(err.message || err))));
const drop = $('drop');
window.addEventListener('dragover', (e) => {
  e.preventDefault();
  drop.hidden = false;
});
window.addEventListener('dragleave', (e) => {
  if (e.target === drop || !e.relatedTarget) drop.hidden = true;
});
window.addEventListener('drop', (e) => {
  e.preventDefault();
  drop.hidden = true;
  openFiles(e.dataTransfer.files).catch((err) => fail(String(err.message || err)));
});

// ---- MPR slice view ----
function requestSlice() {
  if (!dataset || dataset.kind === 'mesh' || !renderer) return;
  const size = Math.min(1024, Math.max(64, Math.round(mprCanvas.getBoundingClientRect().width * Math.min(window.devicePixelRatio || 1, 2))));
  const w = dataset.ct ? [-160, 240] : dataset.window;
  queue('slice', () => ({ type: 'slice', axis: $('axis').value, position: $('slice').value / 1000, window: w, size }));
}
// Clip the 3D view at the slice: the plane through it, keeping the side
// toward +axis (voxel coordinates, as the protocol takes them).
function sendCut() {
  if (!dataset || dataset.kind === 'mesh') return;
  if (!$('cut').checked) {
    queue('clip', () => ({ type: 'clip', planes: [] }));
    return;
  }
  const k = { x: 0, y: 1, z: 2 }[$('axis').value];
  const p = dataset.dims.map((d) => d / 2);
  p[k] = dataset.dims[k] * ($('slice').value / 1000);
  const n = [0, 0, 0];
  n[k] = 1;
  queue('clip', () => ({ type: 'clip', planes: [[...p, ...n]] }));
}
const onSliceMove = () => {
  requestSlice();
  if ($('cut').checked) sendCut();
};
$('axis').addEventListener('change', onSliceMove);
$('slice').addEventListener('input', onSliceMove);
$('cut').addEventListener('change', sendCut);

// ---- panels (a phone: the 3D view takes the screen, the panels slide in) ----
for (const [tab, panel] of [['tab-mpr', 'mprbox'], ['tab-tf', 'tfbox']]) {
  $(tab).addEventListener('click', () => {
    const open = !document.body.classList.contains(`open-${panel}`);
    document.body.classList.remove('open-mprbox', 'open-tfbox');
    if (open) document.body.classList.add(`open-${panel}`);
    $(tab).setAttribute('aria-expanded', String(open));
    requestAnimationFrame(() => {
      drawTf();
      requestSlice();
    });
  });
}

// ---- transfer-function editor (tf.js) ----
// Imported with the page's own query: the server answers nothing without the token.
const { createTfEditor } = await import(`./tf.js${new URL(import.meta.url).search}`);
const tfEditor = createTfEditor({
  canvas: tfCanvas,
  color: $('color'),
  onChange: (tf) => queue('tf', () => ({ type: 'tf', tf })),
  onInteract: interact,
});
const drawTf = () => tfEditor.draw();
function clamp(v, lo, hi) {
  return Math.min(hi, Math.max(lo, v));
}

let resizeTimer = null;
window.addEventListener('resize', () => {
  clearTimeout(resizeTimer);
  resizeTimer = setTimeout(() => {
    sendView(qualityMsg());
    drawTf();
    requestSlice();
  }, 150);
});

// What `bench/web` reads of the local renderer (its frames' own times).
window.mobivisBench = () => (renderer && renderer.bench ? renderer.bench() : null);

// The final frame as a PNG data URL, read back from the render target.
window.mobivisSnapshot = async () => {
  if (!renderer) throw new Error('nothing renders yet');
  return renderer.snapshot();
};

if (!served && !url.volume) {
  $('dataset').hidden = true;
  setStatus('open a volume (open… or drop it here): it is rendered on this device and never leaves it', false);
}
if (!served) {
  $('backend').querySelector('option[value=remote]').disabled = true;
}
if (!localAvailable) {
  for (const v of ['webgpu', 'webgl2']) $('backend').querySelector(`option[value=${v}]`).disabled = true;
}
if (served || url.volume) {
  choose().catch((e) => fail(String(e.message || e)));
} else {
  // A static page without a volume: open the GPU now, load what the user opens.
  initialMessages()
    .then(() => switchTo(url.backend === 'auto' || url.backend === 'remote' ? 'local' : url.backend, 'local rendering (a static page: no server)'))
    .catch((e) => fail(String(e.message || e)));
}
