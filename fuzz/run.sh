#!/usr/bin/env bash
# Runs every fuzz target (fuzz/targets.txt) under libFuzzer for SECONDS in
# all (default 600), split evenly between them (one per core at a time), each from its seeds (tiny
# valid files written by crates/mobivis-io/tests/fuzz_seeds.rs) and the
# corpus it grew before (fuzz/corpus/TARGET, kept between runs).
#
# A crash — a panic, an error that is not bad input, a message of more than
# one line, an allocation past the cap, a hang over 10 s — ends that
# target; libFuzzer saves the input under fuzz/artifacts/TARGET/ and the
# script goes on with the others, then exits 1 naming each target that
# crashed. Replay one with
#   cd fuzz && cargo +nightly fuzz run -O -a -s none TARGET artifacts/TARGET/crash-…
# and turn it into a regression test of the reader (tests/io/…).
#
#   bash fuzz/run.sh [SECONDS] [TARGET...]
#
# Needs the nightly toolchain (rustup's) and cargo-fuzz (installed from
# crates.io when missing). Built with optimizations and debug assertions
# (overflow checks: an overflow in a parser is a crash here), no sanitizer:
# the readers are safe Rust, and their C-free dependencies are too.
set -euo pipefail
cd "$(dirname "$0")/.."
total="${1:-600}"
shift || true
if [ $# -gt 0 ]; then targets=("$@"); else mapfile -t targets < fuzz/targets.txt; fi
command -v cargo-fuzz >/dev/null || cargo install -q cargo-fuzz --version 0.13.2
MOBIVIS_FUZZ_SEEDS="$PWD/fuzz/seeds" cargo test -q -p mobivis-io --test fuzz_seeds >/dev/null
cd fuzz
flags=(-O -a -s none)
cargo +nightly fuzz build "${flags[@]}"
bin="target/$(rustc +nightly -vV | sed -n 's/^host: //p')/release"
jobs="${FUZZ_JOBS:-$(nproc)}"
per=$(( total * jobs / ${#targets[@]} ))
[ "$per" -ge 1 ] || per=1
mkdir -p logs
# One target per core at a time (FUZZ_JOBS overrides): each runs `per`
# seconds, so the whole pass takes about SECONDS.
run_one() {
  local t="$1" start status runs
  mkdir -p "corpus/$t"
  start=$(date +%s)
  mkdir -p "artifacts/$t"
  # The binary itself, not `cargo fuzz run`: that would rebuild it (and
  # take cargo's lock) each time.
  if "$bin/$t" -artifact_prefix="artifacts/$t/" -max_total_time="$per" -timeout=10 -rss_limit_mb=2048 \
      -print_final_stats=1 "corpus/$t" "seeds/$t" >"logs/$t.log" 2>&1; then
    status=ok
  else
    status=CRASH
  fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "logs/$t.log" | grep -o '[0-9]*$' || echo "?")
  echo "fuzz: $t: $status, $runs inputs in $(( $(date +%s) - start )) s, corpus $(find "corpus/$t" -type f | wc -l) files"
  echo "$status" >"logs/$t.status"
}
rm -f logs/*.status
for t in "${targets[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
  run_one "$t" &
done
wait
failed=()
for t in "${targets[@]}"; do
  [ "$(cat "logs/$t.status" 2>/dev/null)" = ok ] || failed+=("$t")
done
for t in "${failed[@]}"; do
  echo "fuzz: --- $t ---"
  grep -v '^#\|^INFO\|^"' "logs/$t.log" | tail -25
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: crashed: ${failed[*]} (inputs in fuzz/artifacts/)"
  exit 1
fi
echo "fuzz: ${#targets[@]} targets, ${per} s each, ${jobs} at a time: no crash"
