// The transfer-function editor of the viewer: the opacity points of a 1D
// transfer function over the dataset's histogram (log scale), dragged with
// a finger or the mouse (x: value, y: opacity); a tap on empty space adds a
// point, a double tap removes one, the colour picker sets the colour at the
// selected point. The hit radius is finger-sized. It edits the function the
// renderer answered (a `dataset` or `tf` message) and hands every change to
// `onChange` (the UI sends it as a `tf` message); `onInteract(active)`
// brackets a drag, as for the 3D view.
'use strict';

export function createTfEditor({ canvas, color, onChange, onInteract }) {
  const tctx = canvas.getContext('2d');
  const tfCanvas = canvas;
  let dataset = null; // the `dataset` message
  let tf = null; // the transfer function being edited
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
    onChange(copy);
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
    color.value = `#${c.join('')}`;
    onInteract(true);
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
    if (dragging >= 0) onInteract(false);
    dragging = -1;
  };
  tfCanvas.addEventListener('pointerup', tfRelease);
  tfCanvas.addEventListener('pointercancel', tfRelease);
  color.addEventListener('input', (e) => {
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

  return {
    // A new dataset (its range and histogram) and the function it shows.
    setDataset(d) {
      dataset = d;
      tf = d ? d.tf : null;
      selected = -1;
      drawTf();
    },
    // The function now in use (after a preset).
    setTf(t) {
      tf = t;
      selected = -1;
      drawTf();
    },
    draw: drawTf,
  };
}
