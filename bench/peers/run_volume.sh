#!/usr/bin/env bash
# Runs mobivis' volume bench — with and without empty-space skipping, on GL
# (llvmpipe, the driver VTK uses) and on Vulkan (lavapipe) — and the VTK peer
# (vtk_volume.py, vtkGPUVolumeRayCastMapper) on the same volume, transfer
# function, image size, frame count, sample distance and camera path, scores
# every first frame against mobivis' CPU reference, then prints the table and
# the ratios of the median frame times.
#
#   bash bench/peers/run_volume.sh [--protocol vtk] [--input FILE] [--preset NAME] [--size WxH] [--frames N] [--out DIR]
#
# Default: the CT with ct-bone at 512x512, 50 frames. --protocol vtk: VTK's
# TestGPURayCastMapperBenchmark scene (256^3 wavelet, vtk-wavelet, 900x900,
# 100 frames after 20, one sample per voxel).
# Writes DIR/mobivis-{gl,vulkan}.json, DIR/vtk.json, DIR/vtk.png,
# DIR/reference.png (the CPU reference of the first frame) and
# DIR/volume_peers.json (runs mobivis/skip, mobivis/noskip — GL — then the
# Vulkan runs as mobivis/skip-vulkan, mobivis/noskip-vulkan, and vtk/gpu-raycast).
# Env: MOBIVIS_DATA (default ../shared/data, relative to the repo root),
#      PYTHON (interpreter used to create bench/.venv, default python3).
set -euo pipefail

VTK_PIN="vtk==9.7.2"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$ROOT"

INPUT="${MOBIVIS_DATA:-../shared/data}/volumes/cranium_ct.nhdr"
PROTOCOL=""
SIZE=""
FRAMES=""
OUT="bench/out"
PRESET=""

usage() { sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --protocol) PROTOCOL="$2"; shift 2 ;;
    --input) INPUT="$2"; shift 2 ;;
    --preset) PRESET="$2"; shift 2 ;;
    --size) SIZE="$2"; shift 2 ;;
    --frames) FRAMES="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "run_volume.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done
case "$PROTOCOL" in
  "") PRESET="${PRESET:-ct-bone}"; SIZE="${SIZE:-512x512}"; FRAMES="${FRAMES:-50}"; WARMUP=5
      [[ -f "$INPUT" ]] || { echo "run_volume.sh: no input volume at '$INPUT' (set --input or MOBIVIS_DATA)" >&2; exit 2; } ;;
  vtk) PRESET="${PRESET:-vtk-wavelet}"; SIZE="${SIZE:-900x900}"; FRAMES="${FRAMES:-100}"; WARMUP=20 ;;
  *) echo "run_volume.sh: --protocol '$PROTOCOL': the one protocol is 'vtk'" >&2; exit 2 ;;
esac
TF="crates/mobivis-data/presets/${PRESET}.json"
[[ -f "$TF" ]] || { echo "run_volume.sh: no transfer function at '$TF'" >&2; exit 2; }
mkdir -p "$OUT"

# 1. Python env with VTK + numpy (bench/.venv is git-ignored).
VENV="bench/.venv"
PY="$VENV/bin/python"
if [[ ! -x "$PY" ]]; then
  echo "== creating $VENV"
  "${PYTHON:-python3}" -m venv "$VENV"
fi
if ! "$PY" -c "import vtkmodules.vtkCommonCore as c, numpy, sys; sys.exit(c.vtkVersion.GetVTKVersion() != '${VTK_PIN#vtk==}')" 2>/dev/null; then
  echo "== installing $VTK_PIN numpy into $VENV"
  "$PY" -m pip install --quiet --upgrade pip
  "$PY" -m pip install --quiet "$VTK_PIN" numpy
fi

# 2a. mobivis (jitter off, as VTK's), on GL (llvmpipe: the driver VTK uses, so the ratio is not a
#     driver comparison) and on Vulkan (lavapipe), each with and without
#     skipping; the Vulkan run also writes the CPU reference of the first frame.
# Same start view as vtk_volume.py: facing the patient (azimuth 0, elevation 0).
if [[ -n "$PROTOCOL" ]]; then
  SCENE=(--protocol "$PROTOCOL" --preset "$PRESET" --size "$SIZE" --frames "$FRAMES" --no-jitter)
else
  SCENE=(--input "$INPUT" --preset "$PRESET" --size "$SIZE" --frames "$FRAMES" --warmup "$WARMUP" --camera 0,0 --compare-skip --no-jitter)
fi
cargo build --release -q -p mobivis
for backend in gl vulkan; do
  echo "== mobivis ($backend): ${PROTOCOL:+protocol $PROTOCOL, }${PROTOCOL:-$INPUT} ${SIZE} ${FRAMES} frames, preset $PRESET"
  REF=()
  if [[ $backend == vulkan ]]; then REF=(--save-reference "$OUT/reference.png"); fi
  MOBIVIS_BACKEND=$backend target/release/mobivis bench volume "${SCENE[@]}" "${REF[@]}" --json "$OUT/mobivis-$backend.json"
done

# The same sample distance as mobivis used.
STEP="$("$PY" -c '
import json, sys
runs = json.load(open(sys.argv[1]))["runs"]
print(repr(float(runs[0]["step_mm"])))
' "$OUT/mobivis-gl.json")"

# 2b. VTK (OpenGL through EGL; llvmpipe when there is no GPU).
if [[ -n "$PROTOCOL" ]]; then SRC=(--wavelet 256); else SRC=(--input "$INPUT"); fi
echo "== vtk: ${SRC[*]} ${SIZE} ${FRAMES} frames, step ${STEP} mm"
"$PY" bench/peers/vtk_volume.py "${SRC[@]}" --size "$SIZE" --frames "$FRAMES" --warmup "$WARMUP" \
  --step-mm "$STEP" --tf "$TF" --mode composite --json "$OUT/vtk.json" --png "$OUT/vtk.png" \
  --reference "$OUT/reference.png" --cell-data

# 3. Table, ratios, combined JSON.
"$PY" - "$OUT/mobivis-gl.json" "$OUT/mobivis-vulkan.json" "$OUT/vtk.json" "$OUT/volume_peers.json" <<'EOF'
import json, sys

gl, vk, vtk = (json.load(open(p)) for p in sys.argv[1:4])

def run(doc, name):
    for r in doc["runs"]:
        if r["name"] == name:
            return dict(r)
    sys.exit(f"no run {name} in the mobivis JSON")

def backend(r):
    a = r.get("adapter") or {}
    return f'{a.get("backend", "?")}: {a.get("name", "?")}'

rows = []
for doc, suffix in ((gl, ""), (vk, "-vulkan")):
    for name in ("mobivis/skip", "mobivis/noskip"):
        r = run(doc, name)
        r["name"] = name + suffix
        r["adapter"] = doc.get("adapter")
        rows.append(r)
v = dict(vtk["runs"][0], adapter=vtk.get("adapter"))
rows.append(v)

def f(x, fmt):
    return "-" if x is None else format(x, fmt)

head = ("run", "backend", "ms p50", "ms p95", "samples/frame", "upper bound", "PSNR dB")
table = [(r["name"], backend(r), f(r["ms_p50"], ".2f"), f(r["ms_p95"], ".2f"),
          f(None if r is v else r.get("samples_per_frame"), ".4g"),
          f(r.get("samples_upper_bound", r.get("samples_per_frame")), ".4g"),
          f(r.get("psnr_vs_reference"), ".1f")) for r in rows]
w = [max(len(x[i]) for x in table + [head]) for i in range(len(head))]
fmt = "  ".join(("{:<%d}" if i < 2 else "{:>%d}") % w[i] for i in range(len(head)))
m = rows[0]
print()
print(f'{m.get("width")}x{m.get("height")}, {m.get("frames")} frames, step {v.get("step_mm")} mm, input {v.get("input")}')
print(fmt.format(*head))
for t in table:
    print(fmt.format(*t))
print("samples/frame: taken by mobivis' rays (CPU twin: early termination and skipping); upper bound: "
      "every sample inside the box (both renderers count it the same way)")
print("PSNR: the first timed frame against mobivis' CPU reference (reference.png)")
for r in rows[:4]:
    ratio = v["ms_p50"] / r["ms_p50"]
    verdict = f"{ratio:.2f}x faster" if ratio >= 1.0 else f"{1.0 / ratio:.2f}x slower"
    print(f'vtk p50 / {r["name"]} p50 = {ratio:.2f}: mobivis is {verdict}')
for a, b in ((rows[1], rows[0]), (rows[3], rows[2])):
    print(f'{b["name"]}: {a["ms_p50"] / b["ms_p50"]:.2f}x lower frame time than {a["name"]}, '
          f'{a["samples_per_frame"] / max(b["samples_per_frame"], 1):.2f}x fewer samples, '
          f'image max difference {b.get("max_diff_vs_noskip", "?")}/255')

combined = {"bench": "volume", "adapter": gl.get("adapter"), "input": v.get("input"), "runs": rows}
with open(sys.argv[4], "w") as fh:
    json.dump(combined, fh, indent=2)
    fh.write("\n")
print(f"wrote {sys.argv[4]}")
EOF
