#!/usr/bin/env bash
# The short fuzz pass of CI: every fuzz target for about 30 seconds, failing on any crash,
# timeout (10 s for one input) or runaway allocation (see src/lib.rs).
#
#   bash fuzz/run-short.sh                    (from anywhere)
#   KAMAE_FUZZ_SECONDS=120 bash fuzz/run-short.sh
#   KAMAE_FUZZ_TARGET_DIR=DIR bash fuzz/run-short.sh   (keep the fuzz build across clones)
#
# Installs cargo-fuzz if it is missing. Stable toolchain: no sanitizer (`-s none`), debug
# assertions and overflow checks on (cargo-fuzz's default). For a quick build the short pass
# compiles at opt-level 1 without debug info, into its own target folder (fuzz/target/short), so
# that it never rebuilds the opt-level 3 binaries of the long campaigns (RELIABILITY.md). Each target
# starts from the committed seeds (fuzz/seeds/TARGET) plus whatever earlier runs added to
# fuzz/corpus/TARGET (not committed). Parallel loops run on one thread (RAYON_NUM_THREADS=1) so a
# target takes one core. A crash leaves its input in fuzz/artifacts/TARGET/; reproduce it with
# `cargo fuzz run -s none TARGET fuzz/artifacts/TARGET/crash-...`.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${KAMAE_FUZZ_SECONDS:-30}
targets=(asf amc bvh database query_line)
target_dir_args=(--target-dir "${KAMAE_FUZZ_TARGET_DIR:-fuzz/target/short}")

if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "installing cargo-fuzz"
  cargo install cargo-fuzz --locked
fi
export CARGO_PROFILE_RELEASE_OPT_LEVEL=1 CARGO_PROFILE_RELEASE_DEBUG=0

started=$(date +%s)
# One build of every target; `cargo fuzz run` below finds it up to date.
cargo fuzz build -s none "${target_dir_args[@]}"
echo "fuzz build: $(( $(date +%s) - started )) s"

summary=()
for t in "${targets[@]}"; do
  mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
  dict=()
  [ -f "fuzz/dicts/$t.dict" ] && dict=("-dict=fuzz/dicts/$t.dict")
  log="fuzz/artifacts/$t/last-run.log"
  echo "--- fuzz $t for ${seconds} s"
  if ! RAYON_NUM_THREADS=1 cargo fuzz run -s none "${target_dir_args[@]}" "$t" \
      "fuzz/corpus/$t" "fuzz/seeds/$t" -- \
      -max_total_time="$seconds" -timeout=10 -print_final_stats=1 "${dict[@]}" >"$log" 2>&1; then
    tail -n 60 "$log"
    echo "FUZZ FAILURE in target $t (log: $log)"
    exit 1
  fi
  done_line=$(grep -E '^#[0-9]+[[:space:]]+DONE' "$log" | tail -n 1 || true)
  echo "$t: ${done_line:-$(tail -n 1 "$log")}"
  summary+=("$t: ${done_line}")
done
echo "--- fuzz summary ($(( $(date +%s) - started )) s in all)"
printf '%s\n' "${summary[@]}"
