// mobivis browser client: shows the frames a `mobivis serve` session streams
// and sends the user's input (protocol: docs/remote-protocol.md). Plain JS,
// no dependencies, works offline.
'use strict';

(() => {
  const $ = (id) => document.getElementById(id);
  const token = document.body.dataset.token || new URLSearchParams(location.search).get('token') || '';
  const frameCanvas = $('frame');
  const mprCanvas = $('mpr');
  const tfCanvas = $('tf');
  const statusLine = $('status');
  const ctx = frameCanvas.getContext('2d');
  const mctx = mprCanvas.getContext('2d');
  const tctx = tfCanvas.getContext('2d');

  // What tests and the status line read.
  const stats = { frames: 0, slices: 0, bytes: 0, errors: [], last: null, latencies: [], connected: false };
  window.mobivis = stats;

  let ws = null;
  let seq = 0;
  const sentAt = new Map(); // seq -> performance.now()
  let expect = null; // the status whose binary comes next
  let dataset = null; // the `dataset` message
  let tf = null; // the transfer function being edited
  const cam = { azimuth: 30, elevation: 15, distance: 1, pan: [0, 0] };
  const frameTimes = [];

  function send(msg, numbered) {
    if (!ws || ws.readyState !== WebSocket.OPEN) return;
    if (numbered) {
      msg.seq = ++seq;
      sentAt.set(msg.seq, performance.now());
      if (sentAt.size > 512) sentAt.delete(sentAt.keys().next().value);
    }
    ws.send(JSON.stringify(msg));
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
      for (const b of queued.values()) send(b(), true);
      queued.clear();
    });
  }

  function frameSize() {
    const r = frameCanvas.getBoundingClientRect();
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    let w = Math.max(16, Math.round(r.width * dpr));
    let h = Math.max(16, Math.round(r.height * dpr));
    // The server's largest useful frame: 1920 on the long side.
    const s = Math.min(1, 1920 / Math.max(w, h));
    return [Math.max(16, Math.round(w * s)), Math.max(16, Math.round(h * s))];
  }

  function sendQuality() {
    const [w, h] = frameSize();
    frameCanvas.width = w;
    frameCanvas.height = h;
    send({ type: 'quality', width: w, height: h, target_ms: 50 }, true);
  }

  function connect() {
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    ws = new WebSocket(`${proto}//${location.host}/ws?token=${encodeURIComponent(token)}`);
    ws.binaryType = 'blob';
    ws.onopen = () => {
      stats.connected = true;
      sendQuality();
    };
    ws.onclose = (e) => {
      stats.connected = false;
      setStatus(`disconnected (${e.code}${e.reason ? ': ' + e.reason : ''}) — reload to reconnect`, true);
    };
    // Messages are handled in order: an image decodes before the next
    // message is looked at (statuses and their images stay paired, acks go
    // out in frame order).
    let chain = Promise.resolve();
    ws.onmessage = (e) => {
      chain = chain
        .then(() => (typeof e.data === 'string' ? onText(JSON.parse(e.data)) : onBinary(e.data)))
        .catch((err) => {
          // One bad message must not stop the ones after it.
          stats.errors.push({ code: 'client', message: String(err) });
          setStatus(`client: ${err}`, true);
        });
    };
  }

  function onText(m) {
    switch (m.type) {
      case 'hello':
        fillSelect($('dataset'), m.datasets.filter((d) => d.kind !== 'environment').map((d) => d.name), m.dataset);
        fillSelect($('preset'), ['(dataset default)'].concat(m.presets), '(dataset default)');
        break;
      case 'dataset':
        dataset = m;
        tf = m.tf;
        $('dataset').value = m.name;
        document.body.classList.toggle('mesh', m.kind === 'mesh');
        $('cut').checked = false;
        if (m.kind === 'mesh') {
          mctx.clearRect(0, 0, mprCanvas.width, mprCanvas.height);
          $('sliceno').textContent = '';
          drawTf();
          break;
        }
        $('iso').value = String(Math.round(((m.iso - m.range[0]) / Math.max(1e-9, m.range[1] - m.range[0])) * 1000));
        drawTf();
        requestSlice();
        break;
      case 'tf':
        tf = m.tf;
        selected = -1;
        drawTf();
        break;
      case 'frame':
      case 'slice':
        expect = m;
        break;
      case 'error':
        stats.errors.push(m);
        setStatus(`server: ${m.code}: ${m.message}`, true);
        break;
    }
  }

  async function onBinary(blob) {
    const m = expect;
    expect = null;
    if (!m) return;
    const img = await createImageBitmap(blob);
    if (m.type === 'frame') {
      // Reduced interactive frames are upsampled here, not on the server.
      ctx.imageSmoothingEnabled = true;
      ctx.drawImage(img, 0, 0, frameCanvas.width, frameCanvas.height);
      send({ type: 'ack', frame: m.frame }, false);
      stats.frames += 1;
      stats.bytes += m.bytes;
      stats.last = m;
      const now = performance.now();
      frameTimes.push(now);
      while (frameTimes.length && now - frameTimes[0] > 1000) frameTimes.shift();
      if (m.input_seq != null && sentAt.has(m.input_seq)) {
        stats.latencies.push(now - sentAt.get(m.input_seq));
        if (stats.latencies.length > 100) stats.latencies.shift();
        for (const k of sentAt.keys()) if (k <= m.input_seq) sentAt.delete(k);
      }
      showStatus(m);
    } else {
      mprCanvas.width = m.width;
      mprCanvas.height = m.height;
      mctx.drawImage(img, 0, 0);
      $('sliceno').textContent = `${m.index + 1}/${m.count}`;
      stats.slices += 1;
    }
    img.close();
  }

  function showStatus(m) {
    const lat = stats.latencies.length ? stats.latencies[stats.latencies.length - 1].toFixed(0) + ' ms' : '–';
    const state = m.interactive ? 'interactive' : m.converged ? 'converged' : `refining ${m.pass + 1}`;
    setStatus(
      `${frameTimes.length} fps · latency ${lat} · ${(m.bytes / 1024).toFixed(1)} KB/frame · ` +
        `${m.width}×${m.height} q${m.quality} · render ${m.render_ms.toFixed(1)} + encode ${m.encode_ms.toFixed(1)} ms · ${state}`,
      false,
    );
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

  function sendCamera() {
    queue('camera', () => ({ type: 'camera', azimuth: cam.azimuth, elevation: cam.elevation, distance: cam.distance, pan: cam.pan.slice() }));
  }

  function interact(active) {
    send({ type: 'interact', active }, false);
  }

  frameCanvas.addEventListener('contextmenu', (e) => e.preventDefault());
  frameCanvas.addEventListener('pointerdown', (e) => {
    frameCanvas.setPointerCapture(e.pointerId);
    pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
    if (pointers.size === 1) interact(true);
    gesture = pointers.size >= 2 ? 'pinch' : e.button === 2 || e.shiftKey ? 'pan' : 'orbit';
  });
  frameCanvas.addEventListener('pointermove', (e) => {
    const p = pointers.get(e.pointerId);
    if (!p) return;
    const r = frameCanvas.getBoundingClientRect();
    if (gesture === 'pinch' && pointers.size >= 2) {
      const [a, b] = [...pointers.values()];
      const before = Math.hypot(a.x - b.x, a.y - b.y);
      const cx0 = (a.x + b.x) / 2, cy0 = (a.y + b.y) / 2;
      p.x = e.clientX;
      p.y = e.clientY;
      const [a2, b2] = [...pointers.values()];
      const after = Math.hypot(a2.x - b2.x, a2.y - b2.y);
      if (before > 1 && after > 1) cam.distance = clamp(cam.distance * (before / after), 0.05, 20);
      cam.pan[0] = clamp(cam.pan[0] + ((a2.x + b2.x) / 2 - cx0) / r.width, -2, 2);
      cam.pan[1] = clamp(cam.pan[1] + ((a2.y + b2.y) / 2 - cy0) / r.height, -2, 2);
    } else {
      const dx = e.clientX - p.x, dy = e.clientY - p.y;
      p.x = e.clientX;
      p.y = e.clientY;
      if (gesture === 'pan') {
        cam.pan[0] = clamp(cam.pan[0] + dx / r.width, -2, 2);
        cam.pan[1] = clamp(cam.pan[1] + dy / r.height, -2, 2);
      } else {
        cam.azimuth = (cam.azimuth - dx * 0.4) % 360;
        cam.elevation = clamp(cam.elevation + dy * 0.4, -89, 89);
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
  frameCanvas.addEventListener('pointerup', release);
  frameCanvas.addEventListener('pointercancel', release);
  let wheelTimer = null;
  frameCanvas.addEventListener(
    'wheel',
    (e) => {
      e.preventDefault();
      if (!wheelTimer) interact(true);
      clearTimeout(wheelTimer);
      wheelTimer = setTimeout(() => {
        wheelTimer = null;
        interact(false);
      }, 200);
      cam.distance = clamp(cam.distance * Math.exp(e.deltaY * 0.001), 0.05, 20);
      sendCamera();
    },
    { passive: false },
  );
  $('reset').addEventListener('click', () => {
    Object.assign(cam, { azimuth: 30, elevation: 15, distance: 1, pan: [0, 0] });
    sendCamera();
  });

  // ---- pickers ----
  $('dataset').addEventListener('change', (e) => send({ type: 'dataset', name: e.target.value }, true));
  $('mode').addEventListener('change', (e) => {
    send({ type: 'mode', mode: e.target.value }, true);
    $('isolabel').style.display = e.target.value === 'iso' ? '' : 'none';
  });
  $('isolabel').style.display = 'none';
  $('preset').addEventListener('change', (e) => {
    if (e.target.value === '(dataset default)') return;
    // The server answers with the preset's points (a `tf` message) for the editor.
    send({ type: 'preset', name: e.target.value }, true);
  });
  $('iso').addEventListener('input', (e) => {
    if (!dataset) return;
    const [lo, hi] = dataset.range;
    queue('iso', () => ({ type: 'iso', value: lo + (hi - lo) * (e.target.value / 1000) }));
  });

  // ---- MPR slice view ----
  function requestSlice() {
    if (!dataset || dataset.kind === 'mesh') return;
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
  const onSlice = () => {
    requestSlice();
    if ($('cut').checked) sendCut();
  };
  $('axis').addEventListener('change', onSlice);
  $('slice').addEventListener('input', onSlice);
  $('cut').addEventListener('change', sendCut);

  // ---- transfer-function editor ----
  // Opacity points are dragged (x: value, y: opacity); the colour picker sets
  // the colour at the selected point's value.
  let selected = -1;
  let dragging = -1;
  let lastTap = { t: 0, i: -1 };

  function span() {
    return dataset ? dataset.range : [0, 1];
  }
  function toValue(x) {
    const [lo, hi] = span();
    return tf && tf.units === 'normalized' ? lo + x * (hi - lo) : x;
  }
  function fromValue(v) {
    const [lo, hi] = span();
    return tf && tf.units === 'normalized' ? (v - lo) / Math.max(1e-9, hi - lo) : v;
  }
  function px(v) {
    const [lo, hi] = span();
    return ((v - lo) / Math.max(1e-9, hi - lo)) * tfCanvas.width;
  }
  function valueAt(xp) {
    const [lo, hi] = span();
    return lo + (xp / tfCanvas.width) * (hi - lo);
  }
  function colorAt(v) {
    const c = tf.color.map((p) => [toValue(p[0]), p[1], p[2], p[3]]).sort((a, b) => a[0] - b[0]);
    if (!c.length) return [1, 1, 1];
    if (v <= c[0][0]) return c[0].slice(1);
    for (let i = 1; i < c.length; i++) {
      if (v <= c[i][0]) {
        const t = (v - c[i - 1][0]) / Math.max(1e-9, c[i][0] - c[i - 1][0]);
        return [1, 2, 3].map((k) => c[i - 1][k] * (1 - t) + c[i][k] * t);
      }
    }
    return c[c.length - 1].slice(1);
  }

  function drawTf() {
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    const r = tfCanvas.getBoundingClientRect();
    tfCanvas.width = Math.max(50, Math.round(r.width * dpr));
    tfCanvas.height = Math.max(50, Math.round(r.height * dpr));
    const W = tfCanvas.width, H = tfCanvas.height;
    tctx.clearRect(0, 0, W, H);
    if (!dataset) return;
    if (dataset.kind === 'mesh') {
      tctx.fillStyle = '#aaa';
      tctx.font = `${12 * dpr}px system-ui`;
      tctx.fillText(`mesh, ${dataset.triangles} triangles: no transfer function or slices`, 8, 18 * dpr);
      return;
    }
    // Histogram, log scale.
    const hist = dataset.histogram;
    const maxLog = Math.log1p(Math.max(...hist));
    tctx.fillStyle = '#3a3a3a';
    for (let i = 0; i < hist.length; i++) {
      const h = (Math.log1p(hist[i]) / Math.max(1e-9, maxLog)) * H;
      tctx.fillRect((i / hist.length) * W, H - h, W / hist.length + 1, h);
    }
    if (!tf || tf.tf2d) {
      tctx.fillStyle = '#aaa';
      tctx.font = `${12 * dpr}px system-ui`;
      tctx.fillText(tf ? '2D transfer function: not editable here' : 'preset in use', 8, 18 * dpr);
      return;
    }
    const pts = tf.opacity.map((p) => [toValue(p[0]), p[1]]);
    // Fill under the opacity curve with the colours.
    const grad = tctx.createLinearGradient(0, 0, W, 0);
    for (let i = 0; i <= 16; i++) {
      const v = valueAt((i / 16) * W);
      const c = colorAt(v).map((x) => Math.round(x * 255));
      grad.addColorStop(i / 16, `rgba(${c[0]},${c[1]},${c[2]},0.6)`);
    }
    tctx.beginPath();
    tctx.moveTo(0, H);
    for (const [v, a] of pts) tctx.lineTo(px(v), H - a * H);
    tctx.lineTo(W, H);
    tctx.closePath();
    tctx.fillStyle = grad;
    tctx.fill();
    tctx.beginPath();
    pts.forEach(([v, a], i) => (i ? tctx.lineTo(px(v), H - a * H) : tctx.moveTo(px(v), H - a * H)));
    tctx.strokeStyle = '#fff';
    tctx.lineWidth = dpr;
    tctx.stroke();
    pts.forEach(([v, a], i) => {
      tctx.beginPath();
      tctx.arc(px(v), H - a * H, (i === selected ? 8 : 6) * dpr, 0, Math.PI * 2);
      const c = colorAt(v).map((x) => Math.round(x * 255));
      tctx.fillStyle = `rgb(${c[0]},${c[1]},${c[2]})`;
      tctx.fill();
      tctx.strokeStyle = i === selected ? '#ff0' : '#000';
      tctx.stroke();
    });
  }

  function sendTf() {
    if (!tf) return;
    tf.opacity.sort((a, b) => a[0] - b[0]);
    tf.color.sort((a, b) => a[0] - b[0]);
    tf.name = 'edited';
    const copy = JSON.parse(JSON.stringify(tf));
    queue('tf', () => ({ type: 'tf', tf: copy }));
  }

  function hit(e) {
    const r = tfCanvas.getBoundingClientRect();
    const sx = tfCanvas.width / r.width, sy = tfCanvas.height / r.height;
    const x = (e.clientX - r.left) * sx, y = (e.clientY - r.top) * sy;
    // A finger-sized radius: 22 CSS pixels.
    let best = -1, bestD = 22 * sx;
    tf.opacity.forEach((p, i) => {
      const d = Math.hypot(px(toValue(p[0])) - x, tfCanvas.height - p[1] * tfCanvas.height - y);
      if (d < bestD) [best, bestD] = [i, d];
    });
    return { i: best, x, y };
  }

  tfCanvas.addEventListener('pointerdown', (e) => {
    if (!tf || tf.tf2d || !dataset) return;
    tfCanvas.setPointerCapture(e.pointerId);
    let { i, x, y } = hit(e);
    const now = performance.now();
    if (i >= 0 && lastTap.i === i && now - lastTap.t < 350 && tf.opacity.length > 2) {
      tf.opacity.splice(i, 1);
      selected = -1;
      lastTap = { t: 0, i: -1 };
      drawTf();
      sendTf();
      return;
    }
    if (i < 0) {
      const v = valueAt(x);
      tf.opacity.push([fromValue(v), clamp(1 - y / tfCanvas.height, 0, 1)]);
      tf.opacity.sort((a, b) => a[0] - b[0]);
      i = tf.opacity.findIndex((p) => p[0] === fromValue(v));
      sendTf();
    }
    lastTap = { t: now, i };
    selected = dragging = i;
    const c = colorAt(toValue(tf.opacity[i][0])).map((k) => Math.round(k * 255).toString(16).padStart(2, '0'));
    $('color').value = `#${c.join('')}`;
    interact(true);
    drawTf();
  });
  tfCanvas.addEventListener('pointermove', (e) => {
    if (dragging < 0 || !tf) return;
    const r = tfCanvas.getBoundingClientRect();
    const x = clamp((e.clientX - r.left) / r.width, 0, 1) * tfCanvas.width;
    const y = clamp((e.clientY - r.top) / r.height, 0, 1) * tfCanvas.height;
    const p = tf.opacity[dragging];
    p[0] = fromValue(valueAt(x));
    p[1] = clamp(1 - y / tfCanvas.height, 0, 1);
    // Keep the order without losing the dragged point.
    tf.opacity.sort((a, b) => a[0] - b[0]);
    dragging = selected = tf.opacity.indexOf(p);
    drawTf();
    sendTf();
  });
  const tfRelease = () => {
    if (dragging >= 0) interact(false);
    dragging = -1;
  };
  tfCanvas.addEventListener('pointerup', tfRelease);
  tfCanvas.addEventListener('pointercancel', tfRelease);
  $('color').addEventListener('input', (e) => {
    if (!tf || selected < 0 || !tf.opacity[selected]) return;
    const hex = e.target.value;
    const rgb = [1, 3, 5].map((k) => parseInt(hex.slice(k, k + 2), 16) / 255);
    const x = tf.opacity[selected][0];
    const existing = tf.color.find((c) => Math.abs(c[0] - x) < 1e-6);
    if (existing) existing.splice(1, 3, ...rgb);
    else tf.color.push([x, ...rgb]);
    drawTf();
    sendTf();
  });

  function clamp(v, lo, hi) {
    return Math.min(hi, Math.max(lo, v));
  }

  let resizeTimer = null;
  window.addEventListener('resize', () => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(() => {
      sendQuality();
      drawTf();
      requestSlice();
    }, 150);
  });

  connect();
})();
