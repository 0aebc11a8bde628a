#!/usr/bin/env bash
# Builds the static viewer: index.html, its JS modules and CSS, and pkg/
# (the local renderer: mobivis-web compiled to WebAssembly, its wasm-bindgen
# glue) into OUT (default target/web/). Open it from any static web server
# (`python3 -m http.server -d target/web`, nginx, …) or let `mobivis serve`
# serve it. Needs the wasm32 target (rustup) and wasm-bindgen-cli at the
# version of the wasm-bindgen crate in Cargo.lock (installed here when
# missing, from crates.io); uses wasm-opt (npm's binaryen) when WASM_OPT
# names one or it is on PATH.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/target/web}"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
cd "$root"

step() { echo "web/build.sh: $*"; }

if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
  step "adding the wasm32-unknown-unknown target"
  rustup target add wasm32-unknown-unknown
fi
version="$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)"
[ -n "$version" ] || { echo "web/build.sh: no wasm-bindgen in Cargo.lock"; exit 1; }
if [ "$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" != "$version" ]; then
  # Not --locked: the CLI's own lockfile pins a crate the registry here lacks.
  step "installing wasm-bindgen-cli $version"
  cargo install --quiet wasm-bindgen-cli --version "$version"
fi

step "cargo build -p mobivis-web (wasm32, profile wasm)"
cargo build --quiet -p mobivis-web --target wasm32-unknown-unknown --profile wasm
wasm="target/wasm32-unknown-unknown/wasm/mobivis_web.wasm"

stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
step "wasm-bindgen --target web"
wasm-bindgen --target web --no-typescript --remove-name-section --remove-producers-section --out-dir "$stage/pkg" "$wasm"
opt="${WASM_OPT:-$(command -v wasm-opt || true)}"
if [ -n "$opt" ]; then
  # The explicit feature set Chromium loads (--all-features gave a module it refused).
  step "wasm-opt -Oz"
  "$opt" -Oz --enable-bulk-memory --enable-nontrapping-float-to-int --enable-sign-ext \
    --enable-reference-types --enable-multivalue --enable-mutable-globals \
    -o "$stage/pkg/mobivis_web_bg.wasm" "$stage/pkg/mobivis_web_bg.wasm"
fi
cp web/index.html web/app.css web/app.js web/remote.js web/local.js web/tf.js "$stage/"
# Swap the finished folder in: a failed build leaves the old one whole.
rm -rf "$out/pkg.old"
[ -d "$out/pkg" ] && mv "$out/pkg" "$out/pkg.old"
cp -R "$stage/." "$out/"
rm -rf "$out/pkg.old"
raw=$(wc -c < "$out/pkg/mobivis_web_bg.wasm")
gz=$(gzip -9 -c "$out/pkg/mobivis_web_bg.wasm" | wc -c)
step "wrote $out (mobivis_web_bg.wasm: $raw bytes, $gz gzipped)"
