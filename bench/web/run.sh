#!/usr/bin/env bash
# bench/web: the browser viewer against the floor and the native GL run,
# on this machine. Usage: bash bench/web/run.sh [OUT.json]
# Needs the CT under $MOBIVIS_DATA (default ../shared/data), target/web
# (bash web/build.sh) and the release CLI (built here when missing).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
out="$(realpath -m "${1:-target/bench-web.json}")"
data="${MOBIVIS_DATA:-$root/../shared/data}"
ct="$data/volumes/cranium_ct.nhdr"
[ -f "$ct" ] || { echo "bench/web: no CT at $ct (set MOBIVIS_DATA)"; exit 2; }
[ -f target/web/pkg/mobivis_web_bg.wasm ] || bash web/build.sh
bin="${MOBIVIS_BIN:-target/release/mobivis}"
[ -x "$bin" ] || cargo build --release -p mobivis
[ -d tests/browser/node_modules/playwright-core ] || (cd tests/browser && npm ci --no-audit --no-fund --silent)
work="$(mktemp -d)"
trap 'kill ${http_pid:-0} 2>/dev/null || true; rm -rf "$work"' EXIT
site="$work/site"
mkdir -p "$site"
cp -R target/web/. "$site/"
cp bench/web/floor.html bench/web/floor.js "$site/"
cp "$ct" "$(dirname "$ct")/cranium_ct_256x256x108_i16le.raw" "$site/"
# A 256³ int16 phantom for the first-frame goal.
node -e '
  const n = 256, b = Buffer.alloc(n * n * n * 2);
  let i = 0;
  for (let z = 0; z < n; z++) for (let y = 0; y < n; y++) for (let x = 0; x < n; x++) {
    const r = Math.hypot(x - n / 2, y - n / 2, z - n / 2) / (n / 2);
    b.writeInt16LE(r < 0.3 ? 1000 : r < 0.7 ? 40 : r < 0.8 ? 1400 : -1000, 2 * i++);
  }
  require("fs").writeFileSync(process.argv[1] + "/phantom256.raw", b);
  require("fs").writeFileSync(process.argv[1] + "/phantom256.nhdr",
    `NRRD0004\ntype: short\ndimension: 3\nsizes: ${n} ${n} ${n}\nspacings: 1 1 1\nencoding: raw\nendian: little\ndata file: phantom256.raw\n`);
' "$site"
echo "bench/web: the native GL run (mobivis bench volume --drag 30, 512², the CT)"
MOBIVIS_BACKEND=gl "$bin" bench volume --input "$ct" --size 512x512 --drag 30 --json "$work/native.json" > "$work/native.log"
port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
python3 -m http.server --bind 127.0.0.1 "$port" -d "$site" > "$work/http.log" 2>&1 &
http_pid=$!
for _ in $(seq 1 50); do python3 -c "import sys, urllib.request; urllib.request.urlopen(sys.argv[1])" "http://127.0.0.1:$port/index.html" 2> /dev/null && break; sleep 0.2; done
node bench/web/bench.mjs "http://127.0.0.1:$port/" "$out" "$work/native.json" "$site/pkg/mobivis_web_bg.wasm"
