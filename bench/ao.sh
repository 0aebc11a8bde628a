#!/usr/bin/env bash
# The seed's SSAO table on this machine's driver: every algorithm naive,
# optimized and optimized + progressive — AO pass time, speed-up and error
# against ray-traced AO (256 rays per pixel, the same radius) — on the
# 202K-triangle dragon and the 2CylinderEngine glTF sample:
#   bash bench/ao.sh [OUTDIR]        (MOBIVIS_BACKEND picks vulkan or gl)
set -euo pipefail
cd "$(dirname "$0")/.."
data="${MOBIVIS_DATA:-../shared/data}/meshes"
out="${1:-target/bench-ao}"
mkdir -p "$out"
cargo build --release -q -p mobivis
bin=target/release/mobivis
backend="${MOBIVIS_BACKEND:-auto}"
for m in "dragon_vrip_res2.ply.gz --camera 30,20,0.75" "gltf/2CylinderEngine-glTF-Binary/2CylinderEngine.glb --camera 35,25,0.7"; do
  file="${m%% *}"; extra="${m#"$file"}"
  name="$(basename "$file" | cut -d. -f1)"
  # shellcheck disable=SC2086
  "$bin" bench ao "$data/$file" $extra --frames "${FRAMES:-20}" --json "$out/$name-$backend.json" | tee "$out/$name-$backend.txt"
done
