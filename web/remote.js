// The remote renderer: a `mobivis serve` session over its WebSocket
// (docs/remote-protocol.md). It takes the same view messages as the local
// renderer (local.js) and reports the same way: `onMessage` gets the
// server's text messages (dataset, tf, frame, slice, error), frames are
// drawn into the 2D canvas given, slices go to `onSlice`.
'use strict';

export class RemoteRenderer {
  constructor({ token, session, canvas, onMessage, onSlice, onClose }) {
    this.kind = 'remote';
    this.token = token;
    this.session = session || '';
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.onMessage = onMessage;
    this.onSlice = onSlice;
    this.onClose = onClose;
    this.ws = null;
    this.seq = 0;
    this.sentAt = new Map(); // seq -> performance.now()
    this.expect = null; // the status whose binary comes next
    this.lastViewSeq = 0; // the newest numbered view message
    this.caughtUp = false; // a frame showed it
    this.final = false;
    this.still = null; // the last converged frame, at its own size
    this.stats = { frames: 0, slices: 0, bytes: 0, latencies: [] };
  }

  // Connects; resolves with the `hello` message.
  start() {
    return new Promise((resolve, reject) => {
      const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
      const sid = this.session ? `&session=${encodeURIComponent(this.session)}` : '';
      const ws = new WebSocket(`${proto}//${location.host}/ws?token=${encodeURIComponent(this.token)}${sid}`);
      this.ws = ws;
      ws.binaryType = 'blob';
      let hello = false;
      ws.onclose = (e) => {
        if (!hello) reject(new Error(`the server closed the connection (${e.code})`));
        if (this.ws === ws && this.onClose) this.onClose(e);
      };
      // Messages are handled in order: an image decodes before the next
      // message is looked at (statuses and their images stay paired, acks go
      // out in frame order).
      let chain = Promise.resolve();
      ws.onmessage = (e) => {
        chain = chain
          .then(() => {
            if (typeof e.data !== 'string') return this.onBinary(e.data);
            const m = JSON.parse(e.data);
            if (m.type === 'hello' && !hello) {
              hello = true;
              resolve(m);
            }
            return this.onText(m);
          })
          .catch((err) => this.onMessage({ type: 'error', code: 'client', message: String(err) }));
      };
    });
  }

  stop() {
    const ws = this.ws;
    this.ws = null;
    if (ws) ws.close();
  }

  // Sends one view message (numbered: its frame reports the latency).
  send(msg) {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return;
    msg = Object.assign({}, msg);
    if (msg.type !== 'ack' && msg.type !== 'slice') {
      msg.seq = ++this.seq;
      this.sentAt.set(msg.seq, performance.now());
      if (this.sentAt.size > 512) this.sentAt.delete(this.sentAt.keys().next().value);
      this.lastViewSeq = msg.seq;
      this.caughtUp = false;
      this.final = false;
    }
    this.ws.send(JSON.stringify(msg));
  }

  onText(m) {
    if (m.type === 'frame' || m.type === 'slice') {
      this.expect = m;
      return;
    }
    this.onMessage(m);
  }

  async onBinary(blob) {
    const m = this.expect;
    this.expect = null;
    if (!m) return;
    const img = await createImageBitmap(blob);
    if (m.type === 'frame') {
      // Reduced interactive frames are upsampled here, not on the server.
      this.ctx.imageSmoothingEnabled = true;
      this.ctx.drawImage(img, 0, 0, this.canvas.width, this.canvas.height);
      this.ws && this.ws.send(JSON.stringify({ type: 'ack', frame: m.frame }));
      this.stats.frames += 1;
      this.stats.bytes += m.bytes;
      const now = performance.now();
      if (m.input_seq != null && this.sentAt.has(m.input_seq)) {
        this.stats.latencies.push(now - this.sentAt.get(m.input_seq));
        if (this.stats.latencies.length > 100) this.stats.latencies.shift();
        for (const k of this.sentAt.keys()) if (k <= m.input_seq) this.sentAt.delete(k);
      }
      if (m.input_seq != null && m.input_seq >= this.lastViewSeq) this.caughtUp = true;
      if (this.lastViewSeq === 0) this.caughtUp = true;
      if (m.converged && !m.interactive) {
        if (this.still) this.still.close();
        this.still = img;
        if (this.caughtUp) this.final = true;
      } else {
        img.close();
      }
      m.backend = 'remote';
      m.latency = this.stats.latencies.length ? this.stats.latencies[this.stats.latencies.length - 1] : null;
      this.onMessage(m);
    } else {
      this.stats.slices += 1;
      this.onSlice(m, img);
      img.close();
    }
  }

  // The last converged frame as a PNG data URL, at the frame's own size.
  async snapshot() {
    if (!this.still) throw new Error('no still frame yet');
    const c = document.createElement('canvas');
    c.width = this.still.width;
    c.height = this.still.height;
    c.getContext('2d').drawImage(this.still, 0, 0);
    return c.toDataURL('image/png');
  }
}
