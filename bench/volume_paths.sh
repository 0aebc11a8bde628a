#!/usr/bin/env bash
# Issue 6's table on this machine's driver: every path (3D texture, mosaic,
# packed mosaic, 2D slice stacks, view-aligned slices) × every texel format
# the adapter samples there (full precision and BC4 / BC1 on Vulkan, ETC2 /
# EAC / ASTC on the GL backend), with GPU bytes, compression ratio, PSNR
# against the CPU reference and the uncompressed 3D path, and ms per frame,
# on the CT and the MNI T1 MRI of $MOBIVIS_DATA:
#   bash bench/volume_paths.sh [OUTDIR]        (MOBIVIS_BACKEND picks vulkan or gl)
set -euo pipefail
cd "$(dirname "$0")/.."
data="${MOBIVIS_DATA:-../shared/data}/volumes"
out="${1:-target/bench-volume-paths}"
mkdir -p "$out"
cargo build --release -q -p mobivis
bin=target/release/mobivis
backend="${MOBIVIS_BACKEND:-auto}"
for file in cranium_ct.nhdr mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz; do
  name="${file%%.*}"
  "$bin" bench volume --input "$data/$file" --compare-paths --no-skip --size "${SIZE:-256x256}" \
    --frames "${FRAMES:-10}" --warmup 2 --json "$out/$name-$backend.json" | tee "$out/$name-$backend.txt"
done
