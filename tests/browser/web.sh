#!/usr/bin/env bash
# The browser test of the local renderer (web.mjs): the static viewer of
# `web/build.sh` on nginx (a plain static server, as a user would host it),
# the CT and a .mvol baked for WebGL2 beside it, CPU references of every
# case from `mobivis render volume --cpu`, and `mobivis serve --web` for the
# switch and hybrid checks. Needs target/debug/mobivis and target/web.
# Without MOBIVIS_DATA a generated phantom stands in for the CT (and says so).
set -euo pipefail
cd "$(dirname "$0")"
bin="$(realpath "${MOBIVIS_BIN:-../../target/debug/mobivis}")"
web="$(realpath "${MOBIVIS_WEB:-../../target/web}")"
[ -x "$bin" ] || { echo "web test: build mobivis first (cargo build -p mobivis)"; exit 2; }
[ -f "$web/pkg/mobivis_web_bg.wasm" ] || { echo "web test: build the viewer first (bash web/build.sh)"; exit 2; }
[ -d node_modules/playwright-core ] || npm ci --no-audit --no-fund --silent
work="$(mktemp -d)"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
site="$work/site"
mkdir -p "$site" "$work/data"
cp -R "$web/." "$site/"

ct="${MOBIVIS_DATA:-}/volumes/cranium_ct.nhdr"
if [ -n "${MOBIVIS_DATA:-}" ] && [ -f "$ct" ]; then
  cp "$ct" "$(dirname "$ct")/cranium_ct_256x256x108_i16le.raw" "$site/"
  name=cranium_ct.nhdr
else
  echo "web test: MOBIVIS_DATA has no volumes/cranium_ct.nhdr: the real CT is skipped, a 64³ phantom stands in"
  node -e '
    const n = 64, b = Buffer.alloc(n * n * n * 2);
    let i = 0;
    for (let z = 0; z < n; z++) for (let y = 0; y < n; y++) for (let x = 0; x < n; x++) {
      const r = Math.hypot(x - n / 2, y - n / 2, (z - n / 2) * 1.2) / (n / 2);
      const v = r < 0.3 ? 1000 : r < 0.7 ? 40 + 30 * Math.sin(x / 3) : r < 0.8 ? 1400 : -1000;
      b.writeInt16LE(v, 2 * i++);
    }
    const h = `NRRD0004\ntype: short\ndimension: 3\nsizes: ${n} ${n} ${n}\nspacings: 1 1 1.2\nencoding: raw\nendian: little\ndata file: phantom.raw\n`;
    require("fs").writeFileSync(process.argv[1] + "/phantom.nhdr", h);
    require("fs").writeFileSync(process.argv[1] + "/phantom.raw", b);
  ' "$site"
  name=phantom.nhdr
fi
base="${name%.nhdr}"
cp "$site/$name" "$site/"*.raw "$work/data/"
"$bin" bake volume "$site/$name" --target webgl2 -o "$site/$base.mvol" > "$work/bake.log"

# The CPU references. A still frame in the page is the mean of four passes
# offset by a quarter step each: the reference samples at a quarter of the
# half-voxel step. The exact mode renders one pass on the voxel lattice.
refs() { # NAME INPUT FLAGS...
  local n="$1" in="$2"
  shift 2
  "$bin" render volume "$in" --cpu "$@" -o "$work/ref-$n.png" > /dev/null
}
cases="["
for input in "$name" "$base.mvol"; do
  tag="${input##*.}"
  refs "composite-$tag" "$site/$input" --size 256x256 --step 0.125
  refs "mip-$tag" "$site/$input" --mode mip --view +z --ortho
  refs "iso-$tag" "$site/$input" --mode iso --size 256x256 --step 0.125
  first=$([ "$input" = "$name" ] && echo true || echo false)
  # The files a user would pick for it (the header and its data file).
  files="[\"$site/$name\",$(for r in "$site"/*.raw; do printf '"%s",' "$r"; done | sed 's/,$//')]"
  cases+="{\"name\":\"composite $input\",\"query\":\"volume=$input&size=256x256\",\"ref\":\"$work/ref-composite-$tag.png\",\"metric\":\"psnr\",\"min\":35,\"interact\":$first,\"served\":\"size=256x256\",\"files\":$files},"
  cases+="{\"name\":\"exact MIP $input\",\"query\":\"volume=$input&mode=mip&view=%2Bz&ortho=1\",\"ref\":\"$work/ref-mip-$tag.png\",\"metric\":\"rms\",\"max\":1.0},"
  cases+="{\"name\":\"iso $input\",\"query\":\"volume=$input&mode=iso&size=256x256\",\"ref\":\"$work/ref-iso-$tag.png\",\"metric\":\"psnr\",\"min\":35},"
done
cases="${cases%,}]"
echo "$cases" > "$work/cases.json"

# A free loopback port.
port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
http="$(port)"
if command -v nginx > /dev/null; then
  mkdir -p "$work/tmp"
  # nginx's workers may run as another user: the site must be readable.
  chmod 755 "$work"
  chmod -R a+rX "$site"
  cat > "$work/nginx.conf" <<CONF
daemon off;
worker_processes 1;
pid $work/nginx.pid;
error_log $work/nginx-error.log;
events { worker_connections 64; }
http {
  include /etc/nginx/mime.types;
  access_log off;
  client_body_temp_path $work/tmp; proxy_temp_path $work/tmp; fastcgi_temp_path $work/tmp; uwsgi_temp_path $work/tmp; scgi_temp_path $work/tmp;
  server { listen 127.0.0.1:$http; root $site; }
}
CONF
  nginx -p "$work" -c "$work/nginx.conf" &
  pids+=($!)
  echo "web test: nginx serves $site on 127.0.0.1:$http"
else
  echo "web test: no nginx here: python's http.server serves the static folder instead"
  python3 -m http.server --bind 127.0.0.1 "$http" -d "$site" > "$work/http.log" 2>&1 &
  pids+=($!)
fi
for _ in $(seq 1 50); do python3 -c "import sys, urllib.request; urllib.request.urlopen(sys.argv[1])" "http://127.0.0.1:$http/index.html" 2> /dev/null && break; sleep 0.2; done

"$bin" serve --data "$work/data" --web "$web" --bind 127.0.0.1:0 > "$work/serve.log" 2>&1 &
pids+=($!)
url=""
for _ in $(seq 1 100); do
  url="$(sed -n 's/^open //p' "$work/serve.log")"
  [ -n "$url" ] && break
  sleep 0.2
done
[ -n "$url" ] || { echo "web test: the server printed no URL"; cat "$work/serve.log"; exit 1; }
sed -n '/^local rendering/p' "$work/serve.log"
node web.mjs "http://127.0.0.1:$http/" "$url" "$work/cases.json" ${MOBIVIS_WEB_SCREENSHOT:+"$MOBIVIS_WEB_SCREENSHOT"}
