#!/usr/bin/env bash
# The browser test: a phantom data folder, `mobivis serve` on a loopback
# port, then browser.mjs in headless Chromium (Debian's, with npm's
# playwright-core). Needs target/debug/mobivis (cargo build -p mobivis).
set -euo pipefail
cd "$(dirname "$0")"
bin="${MOBIVIS_BIN:-../../target/debug/mobivis}"
[ -x "$bin" ] || { echo "browser test: build mobivis first (cargo build -p mobivis)"; exit 2; }
[ -d node_modules/playwright-core ] || npm ci --no-audit --no-fund --silent
work="$(mktemp -d)"
trap 'kill "${pid:-0}" 2>/dev/null || true; rm -rf "$work"' EXIT
# A 64³ phantom: a dense shell around soft tissue and a core, a knob on one side; NRRD float.
node -e '
const n = 64, b = Buffer.alloc(n * n * n * 4);
let i = 0;
for (let z = 0; z < n; z++) for (let y = 0; y < n; y++) for (let x = 0; x < n; x++) {
  const r = Math.hypot(x - n / 2, y - n / 2, (z - n / 2) * 1.2) / (n / 2);
  // A knob outside the shell on +x makes the phantom turn visibly as it orbits.
  const knob = Math.hypot(x - 0.88 * n, y - n / 2, z - n / 2) < 0.1 * n;
  const v = knob ? 1200 : r < 0.3 ? 1000 : r < 0.7 ? 200 + 100 * Math.sin(x / 3) : r < 0.78 ? 1200 : -1000;
  b.writeFloatLE(v, 4 * i++);
}
const h = `NRRD0004\ntype: float\ndimension: 3\nsizes: ${n} ${n} ${n}\nspacings: 1 1 1\nencoding: raw\nendian: little\n\n`;
require("fs").writeFileSync(process.argv[1] + "/phantom.nrrd", Buffer.concat([Buffer.from(h), b]));
' "$work"
"$bin" serve --data "$work" --bind 127.0.0.1:0 > "$work/serve.log" 2>&1 &
pid=$!
for _ in $(seq 1 100); do
  url="$(sed -n 's/^open //p' "$work/serve.log")"
  [ -n "$url" ] && break
  kill -0 "$pid" 2>/dev/null || { cat "$work/serve.log"; exit 1; }
  sleep 0.2
done
[ -n "$url" ] || { echo "browser test: the server printed no URL"; cat "$work/serve.log"; exit 1; }
echo "browser test: $url"
node browser.mjs "$url" "$pid" "$bin" "$work"
