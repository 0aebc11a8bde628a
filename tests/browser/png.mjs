// A PNG decoder for the browser tests (8-bit RGB / RGBA / grey, not
// interlaced: what the CLI and the page write), and the image metrics the
// native tests use: PSNR over RGB, RMS of a channel difference.
import { inflateSync } from 'node:zlib';

export function decodePng(buf) {
  const sig = [137, 80, 78, 71, 13, 10, 26, 10];
  if (!sig.every((b, i) => buf[i] === b)) throw new Error('not a PNG');
  let pos = 8, width = 0, height = 0, depth = 0, color = 0;
  const idat = [];
  while (pos < buf.length) {
    const len = buf.readUInt32BE(pos);
    const type = buf.toString('latin1', pos + 4, pos + 8);
    const data = buf.subarray(pos + 8, pos + 8 + len);
    if (type === 'IHDR') {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      depth = data[8];
      color = data[9];
      if (data[12] !== 0) throw new Error('interlaced PNG');
    } else if (type === 'IDAT') idat.push(data);
    else if (type === 'IEND') break;
    pos += 12 + len;
  }
  const channels = { 0: 1, 2: 3, 4: 2, 6: 4 }[color];
  if (depth !== 8 || !channels) throw new Error(`PNG of depth ${depth}, colour type ${color}`);
  const raw = inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const out = Buffer.alloc(width * height * 4);
  const prev = Buffer.alloc(stride);
  const cur = Buffer.alloc(stride);
  for (let y = 0; y < height; y++) {
    const f = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= channels ? cur[x - channels] : 0;
      const b = prev[x];
      const c = x >= channels ? prev[x - channels] : 0;
      let v = line[x];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) {
        const p = a + b - c;
        const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      cur[x] = v & 255;
    }
    for (let x = 0; x < width; x++) {
      const s = x * channels, d = (y * width + x) * 4;
      if (channels >= 3) [out[d], out[d + 1], out[d + 2]] = [cur[s], cur[s + 1], cur[s + 2]];
      else out[d] = out[d + 1] = out[d + 2] = cur[s];
      out[d + 3] = channels === 4 ? cur[s + 3] : channels === 2 ? cur[s + 1] : 255;
    }
    cur.copy(prev);
  }
  return { width, height, rgba: out };
}

// The mean squared difference of the RGB channels of two images of one size.
function mse(a, b) {
  if (a.width !== b.width || a.height !== b.height) throw new Error(`sizes ${a.width}×${a.height} and ${b.width}×${b.height}`);
  let se = 0, n = 0;
  for (let i = 0; i < a.rgba.length; i += 4) {
    for (let k = 0; k < 3; k++) {
      const d = a.rgba[i + k] - b.rgba[i + k];
      se += d * d;
      n++;
    }
  }
  return se / n;
}

// PSNR over the RGB channels, dB (99 when equal).
export function psnr(a, b) {
  const m = mse(a, b);
  return m === 0 ? 99 : 10 * Math.log10((255 * 255) / m);
}

// RMS of the RGB difference, in units of 1/255.
export function rms(a, b) {
  return Math.sqrt(mse(a, b));
}

export function fromDataUrl(url) {
  const i = url.indexOf('base64,');
  if (i < 0) throw new Error('not a base64 data URL');
  return decodePng(Buffer.from(url.slice(i + 7), 'base64'));
}
