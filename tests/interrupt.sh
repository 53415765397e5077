#!/usr/bin/env bash
# The builder interrupted or failing to write never leaves a partial or corrupt output, keeps an
# existing output intact, names its temporary files recognisably (.NAME.kamae-tmp-PID-N) and
# removes them on the next run.
#
#   bash tests/interrupt.sh            (from anywhere; builds kamae-builder in debug first)
#   KAMAE_BUILDER=path/to/kamae-builder bash tests/interrupt.sh
#
# Cases: a file size limit (ulimit -f: the kernel kills the builder with SIGXFSZ in the middle
# of writing), a full disk (a tiny tmpfs; needs root, skipped when mount is refused), SIGKILL
# and SIGINT after the temporary file is written and before its rename (strace delivers the
# signal at the fsync; skipped without strace), SIGINT and SIGKILL at random moments of a longer
# build, a build that fails on its input, and the clean-up rules (only dead processes'
# temporary files of this very output are removed). Prints one line per check and `N passed, 0 failed` at the end.
set -uo pipefail
# Job control: without it, commands started with `&` in a script ignore SIGINT (POSIX), and the
# builder would never see the Ctrl-C this script sends.
set -m
cd "$(dirname "$0")/.."
repo=$(pwd)

if [ -n "${KAMAE_BUILDER:-}" ]; then
  bin=$KAMAE_BUILDER
else
  cargo build -q -p kamae-builder || exit 1
  bin="${CARGO_TARGET_DIR:-$repo/target}/debug/kamae-builder"
fi
fixtures="$repo/builder/tests/fixtures/build/subjects"
work=$(mktemp -d "${TMPDIR:-/tmp}/kamae-interrupt.XXXXXX")
mnt="$work/full-disk"
cleanup() {
  mountpoint -q "$mnt" 2>/dev/null && umount "$mnt"
  rm -rf "$work"
}
trap cleanup EXIT

passed=0
failed=0
ok() { passed=$((passed + 1)); echo "ok: $*"; }
bad() { failed=$((failed + 1)); echo "FAILED: $*"; }
check() { # check DESCRIPTION COMMAND...
  local what=$1
  shift
  if "$@"; then ok "$what"; else bad "$what"; fi
}

# A quick build (14 KB) and a slow one (about 2 s in debug: 1800 views and the greedy dedup).
quick() { "$bin" build --input "$fixtures" --output "$1" --stride "${STRIDE:-1}" "${@:2}"; }
slow() { quick "$1" --views grid:360x-60,-30,0,30,60 --dedup-threshold 85 "${@:2}"; }
temps_of() { # the temporary files of output $1
  find "$(dirname "$1")" -maxdepth 1 -name ".$(basename "$1").kamae-tmp-*" | sort
}
no_temps() { [ -z "$(temps_of "$1")" ]; }
loads() { "$bin" info "$1" >/dev/null 2>&1; }
complete_temp() { [ -n "$1" ] && [ "$(stat -c %s "$1")" -ge 10000 ]; } # the 14 KB database
same_bytes() { cmp -s "$1" "$2"; }

# An existing output to protect: built with other settings, so that it differs from a new one.
old="$work/old.kamae"
STRIDE=5 quick "$old" >/dev/null 2>&1 || { echo "cannot build the reference database"; exit 1; }
fresh_output() { # fresh_output DIR: DIR/out.kamae, a copy of the old database
  mkdir -p "$1"
  cp "$old" "$1/out.kamae"
  echo "$1/out.kamae"
}

# --- 1. The kernel's file size limit: SIGXFSZ kills the builder in the middle of its write.
out=$(fresh_output "$work/fsize")
(ulimit -f 8; exec "$bin" build --input "$fixtures" --output "$out" --stride 1) >"$work/fsize.log" 2>&1
status=$?
check "ulimit -f: the build fails (status $status)" [ "$status" -ne 0 ]
check "ulimit -f: the existing output is unchanged" same_bytes "$out" "$old"
check "ulimit -f: the existing output still loads" loads "$out"
left=$(temps_of "$out")
if [ -n "$left" ]; then
  size=$(stat -c %s $left)
  check "ulimit -f: the partial temporary file is recognisable ($(basename "$left"), $size bytes)" \
    [ "$size" -le 8192 ]
fi
quick "$out" >"$work/fsize-next.log" 2>&1
check "ulimit -f: the next run succeeds" [ $? -eq 0 ]
if [ -n "$left" ]; then
  check "ulimit -f: the next run says it removed the stale temporary file" \
    grep -q "removed 1 stale temporary file" "$work/fsize-next.log"
fi
check "ulimit -f: no temporary file is left after the next run" no_temps "$out"
check "ulimit -f: the next run's output loads" loads "$out"

# --- 2. A full disk: a 12 KiB tmpfs holding the old output (5 KB); the new one (14 KB) cannot fit.
mkdir -p "$mnt"
if mount -t tmpfs -o size=12k tmpfs "$mnt" 2>/dev/null; then
  cp "$old" "$mnt/out.kamae"
  out="$mnt/out.kamae"
  quick "$out" >"$work/full.log" 2>&1
  status=$?
  check "full disk: the build fails (status $status)" [ "$status" -ne 0 ]
  check "full disk: the error says the disk is full" grep -qi "no space left" "$work/full.log"
  check "full disk: the existing output is unchanged" same_bytes "$out" "$old"
  check "full disk: the existing output still loads" loads "$out"
  check "full disk: no temporary file is left" no_temps "$out"
  umount "$mnt"
else
  echo "skipped: full disk (cannot mount a tmpfs here; needs root)"
fi

# --- 3. Killed after writing the whole temporary file, before it is renamed over the output:
# strace delivers the signal as the builder enters the fsync of its temporary file, so there is
# no timing to get right (`env --default-signal` undoes any SIGINT-ignoring the caller set up).
if command -v strace >/dev/null 2>&1; then
  for sig in KILL INT; do
    out=$(fresh_output "$work/rename-$sig")
    # In the background and waited for: a foreground job dying of SIGINT would make this shell
    # take it as the user's Ctrl-C and stop.
    strace -f -qq -o /dev/null -e trace=fsync,fdatasync \
      -e inject=fsync,fdatasync:signal="$sig":when=1 \
      env --default-signal=INT "$bin" build --input "$fixtures" --output "$out" --stride 1 \
      >/dev/null 2>&1 &
    wait $! 2>/dev/null
    status=$?
    check "SIG$sig before rename: the builder died of the signal (status $status)" [ "$status" -gt 128 ]
    check "SIG$sig before rename: the existing output is unchanged" same_bytes "$out" "$old"
    check "SIG$sig before rename: the existing output still loads" loads "$out"
    left=$(temps_of "$out")
    check "SIG$sig before rename: the complete temporary file is left, recognisable" \
      complete_temp "$left"
    quick "$out" >"$work/rename-next.log" 2>&1
    check "SIG$sig before rename: the next run succeeds and removes it" \
      grep -q "removed 1 stale temporary file" "$work/rename-next.log"
    check "SIG$sig before rename: no temporary file is left" no_temps "$out"
    check "SIG$sig before rename: the next run's output loads" loads "$out"
  done
else
  echo "skipped: kill before rename (no strace)"
fi

# --- 4. SIGINT and SIGKILL at random moments of a 2-second build.
out=$(fresh_output "$work/random")
slow "$work/random-full.kamae" >/dev/null 2>&1
outcomes=""
for i in $(seq 1 8); do
  sig=INT
  [ $((i % 2)) -eq 0 ] && sig=KILL
  cp "$old" "$out"
  # The builder itself in the background (not a shell function, whose subshell would take the
  # signal and leave the builder running).
  env --default-signal=INT "$bin" build --input "$fixtures" --output "$out" --stride 1 \
    --views grid:360x-60,-30,0,30,60 --dedup-threshold 85 >/dev/null 2>&1 &
  pid=$!
  sleep "0.$(( (RANDOM % 19) + 1 ))"
  kill -"$sig" "$pid" 2>/dev/null
  wait "$pid" 2>/dev/null
  if same_bytes "$out" "$old"; then
    outcomes="$outcomes old"
  elif same_bytes "$out" "$work/random-full.kamae"; then
    outcomes="$outcomes new"
  else
    bad "random SIG$sig $i: the output is neither the old nor the complete new database"
  fi
  loads "$out" || bad "random SIG$sig $i: the output does not load"
  kill -0 "$pid" 2>/dev/null && bad "random SIG$sig $i: the builder survived the signal"
done
ok "random SIGINT/SIGKILL x8: the output was always whole (old or new:$outcomes)"
quick "$out" >/dev/null 2>&1
check "random: after the next run no temporary file is left" no_temps "$out"

# --- 5. A build that fails on its input leaves the existing output alone.
out=$(fresh_output "$work/no-input")
mkdir -p "$work/empty-input"
"$bin" build --input "$work/empty-input" --output "$out" >"$work/no-input.log" 2>&1
check "failed build: the builder exits with an error" [ $? -ne 0 ]
check "failed build: the existing output is unchanged" same_bytes "$out" "$old"
check "failed build: no temporary file is left" no_temps "$out"

# --- 6. Clean-up rules: a dead process's temporary file of this output is removed; a live
# process's, or another output's, is left alone.
out=$(fresh_output "$work/rules")
dead="$work/rules/.out.kamae.kamae-tmp-4000000000-0"
live="$work/rules/.out.kamae.kamae-tmp-$$-0"
other="$work/rules/.other.kamae.kamae-tmp-4000000000-0"
echo partial >"$dead"
echo partial >"$live"
echo partial >"$other"
quick "$out" >"$work/rules.log" 2>&1
check "clean-up: a dead process's temporary file is removed" [ ! -e "$dead" ]
check "clean-up: a running process's temporary file is kept" [ -e "$live" ]
check "clean-up: another output's temporary file is kept" [ -e "$other" ]
check "clean-up: the build says what it removed" grep -q "removed 1 stale temporary file" "$work/rules.log"

echo "interrupt.sh: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
