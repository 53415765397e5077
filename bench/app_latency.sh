#!/usr/bin/env bash
# Benchmark (not a test; .ci/run does not run it): the real `kamae` app's frame CPU time during
# gestures, and the latency from a drag's release to the first painted frame with its results
# (results list and match overlay) and with all their thumbnails.
#
# For each database (the built-in one, then the six-times larger stride-1 one built from
# ../shared/cmu into target/bench/stride1.kamae if missing, never committed) it starts the app
# under Xvfb at 1280x800 with KAMAE_FRAME_LOG, taps the ten joints of a stick figure, drags the
# right wrist in 60 pointer steps and releases, BENCH_DRAGS times, then reads the frame log
# (columns documented in app/src/frame_log.rs) and prints a table with the CPU model, the load
# and the date.
#
# Usage: bash bench/app_latency.sh        (from anywhere in the repository)
# Env:   BENCH_DRAGS=5          drags per database
#        BENCH_NO_BUILD=1       use the binaries already built
#        BENCH_BIN=FILE         measure this kamae binary (e.g. an older build kept aside, to
#                               compare old and new code in the same hour) instead of the e2e one
#        BENCH_DISPLAY=98       X display number
#        BENCH_OUT=DIR          where the frame logs are kept (default target/bench)
#        BENCH_BUSY_LOOPS=N     keep N busy loops of the shell running beside the app for the
#                               whole run (other programs keeping every core busy), to check
#                               that no frame waits for a starved worker
#        BENCH_DRIVER=chain     how the drags are driven: `chain` (the default) sends each drag
#                               from one xdotool process, its steps 16 ms apart; `processes`
#                               starts an xdotool and a `sleep` for every step, as the tables
#                               before 2026-12-25 (sixteenth session) were measured (steps some
#                               26 ms apart, and the start-ups on the app's cores)
#        BENCH_RENICE=N         renice the app's worker threads (search, thumbnails, the
#                               thread pool) to N after the taps, to measure what lower
#                               priorities would give
#
# Besides the table it prints the CPU each kind of thread took during the drags, and keeps it
# in $BENCH_OUT/threads-NAME.txt.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
target_dir="${CARGO_TARGET_DIR:-$repo/target}"
out_dir="${BENCH_OUT:-$target_dir/bench}"
mkdir -p "$out_dir"
drags="${BENCH_DRAGS:-5}"
driver="${BENCH_DRIVER:-chain}"
display_number="${BENCH_DISPLAY:-98}"
stride1_db="$out_dir/stride1.kamae"

log() { echo "app_latency: $*" >&2; }
die() {
    echo "" >&2
    echo "app_latency: ERROR: $*" >&2
    echo "" >&2
    exit 1
}

case "$driver" in
    chain | processes) ;;
    *) die "BENCH_DRIVER must be chain or processes, not '$driver'" ;;
esac
for tool in Xvfb xdotool python3; do
    command -v "$tool" >/dev/null || die "$tool is missing (see app/tests/e2e.sh for the packages)"
done

if [ ! -e "$stride1_db" ]; then
    [ -d ../shared/cmu ] || die "../shared/cmu is missing: the stride-1 database cannot be built.
Stage the CMU data there (see the README) and run again."
fi
if [ "${BENCH_NO_BUILD:-0}" != 1 ]; then
    log "building kamae (profile e2e)"
    cargo build --profile e2e -p kamae
    if [ ! -e "$stride1_db" ]; then
        log "building the stride-1 database into $stride1_db"
        cargo run --release -p kamae-builder -- build --stride 1 --input ../shared/cmu \
            --output "$stride1_db"
    fi
fi
bin="${BENCH_BIN:-$target_dir/e2e/kamae}"
# Threads that are given no name of their own (the search's thread pool) carry the binary's,
# cut to Linux's 15 bytes: "kamae", or "kamae-before" for a build kept aside.
bin_comm="$(basename "$bin" | cut -c1-15)"
[ -x "$bin" ] || die "no binary at $bin"
[ -e "$stride1_db" ] || die "no stride-1 database at $stride1_db"

work="$(mktemp -d)"
app_pid=""
xvfb_pid=""
busy_pids=()
cleanup() {
    [ -n "$app_pid" ] && kill "$app_pid" 2>/dev/null || true
    [ -n "$xvfb_pid" ] && kill "$xvfb_pid" 2>/dev/null || true
    for pid in "${busy_pids[@]}"; do kill "$pid" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT

# shellcheck source=../app/tests/xvfb_session.sh
source "$repo/app/tests/xvfb_session.sh"
start_xvfb "$display_number" 1280x800 "$work"

for _ in $(seq "${BENCH_BUSY_LOOPS:-0}"); do
    sh -c 'while :; do :; done' &
    busy_pids+=("$!")
done
[ ${#busy_pids[@]} = 0 ] || log "${#busy_pids[@]} busy loops running beside the app"

# Prints "name run_ns" per thread name of process $1 (threads of one name summed; the main
# thread, whose name is the binary's, is "main"), from the kernel's schedstat, and the X
# server's threads together as "Xvfb".
thread_cpu() {
    local pid="$1" task comm
    {
        for task in /proc/"$pid"/task/*; do
            comm=$(tr ' ' '_' <"$task/comm" 2>/dev/null) || continue
            [ "$(basename "$task")" = "$pid" ] && comm=main
            echo "$comm $(cut -d' ' -f1 "$task/schedstat" 2>/dev/null || echo 0)"
        done
        for task in /proc/"$xvfb_pid"/task/*; do
            echo "Xvfb $(cut -d' ' -f1 "$task/schedstat" 2>/dev/null || echo 0)"
        done
    } | awk '{ sum[$1] += $2 } END { for (c in sum) print c, sum[c] }'
}

# Runs the gestures against the app with database arguments "$2..." and keeps the frame log
# in $out_dir/frames-$1.tsv.
run_one() {
    local name="$1"
    shift
    local status="$work/status-$name.json"
    local frames="$out_dir/frames-$name.tsv"
    rm -f "$frames" "$status"
    KAMAE_STATUS_FILE="$status" KAMAE_STATE_FILE="$work/state-$name.json" \
        KAMAE_FRAME_LOG="$frames" "$bin" "$@" >"$work/app-$name.log" 2>&1 &
    app_pid=$!
    field() { tr -d ' \n' <"$status" | sed -n "s/.*\"$1\":\([^,}]*\).*/\1/p"; }
    canvas_rect() { tr -d ' \n' <"$status" | sed -n 's/.*"canvas_rect":\[\([^]]*\)\].*/\1/p'; }
    for _ in $(seq 600); do
        [ -s "$status" ] && [ -n "$(canvas_rect)" ] && break
        kill -0 "$app_pid" 2>/dev/null || { cat "$work/app-$name.log" >&2; die "the app exited"; }
        sleep 0.1
    done
    [ -s "$status" ] || die "no status file after 60 s"
    local rect="" now w
    for _ in $(seq 40); do
        xdotool mousemove 640 790
        sleep 0.3
        xdotool mousemove 650 792
        sleep 0.4
        now=$(canvas_rect)
        w=$(echo "$now" | awk -F, '{print $3 - $1}')
        if [ "$now" = "$rect" ] && awk -v w="$w" 'BEGIN { exit !(w > 100) }'; then
            break
        fi
        rect="$now"
    done
    local cx cy
    cx=$(echo "$rect" | awk -F, '{printf "%d", ($1 + $3) / 2}')
    cy=$(echo "$rect" | awk -F, '{printf "%d", ($2 + $4) / 2}')
    log "$name: canvas $rect, $(field poses) poses"
    # The stick figure of app/tests/e2e.sh, in input order, tapped quickly.
    local joints=(
        "0 -150" "6 20" "-62 -92" "-92 -18" "58 -200" "84 -270"
        "-38 120" "-52 236" "44 112" "86 224"
    )
    local xy dx dy
    for xy in "${joints[@]}"; do
        read -r dx dy <<<"$xy"
        xdotool mousemove $((cx + dx)) $((cy + dy))
        sleep 0.05
        xdotool click 1
        sleep 0.12
    done
    sleep 1
    if [ -n "${BENCH_RENICE:-}" ]; then
        local tid comm
        for tid in $(ls "/proc/$app_pid/task"); do
            comm=$(cat "/proc/$app_pid/task/$tid/comm" 2>/dev/null || true)
            case "$comm" in
                # Linux keeps 15 bytes of a thread's name: "kamae-thumbnails" reads "kamae-thumbnail".
                kamae-search | kamae-thumbnail*) renice -n "$BENCH_RENICE" -p "$tid" >/dev/null ;;
                "$bin_comm") [ "$tid" != "$app_pid" ] && renice -n "$BENCH_RENICE" -p "$tid" >/dev/null ;;
            esac
        done
        log "$name: worker threads reniced to $BENCH_RENICE"
    fi
    [ "$(field joints_placed)" = 10 ] || log "$name: WARNING: $(field joints_placed) joints placed, not 10"
    sleep 2
    thread_cpu "$app_pid" >"$work/threads-before-$name"
    # Drag the right wrist to a new place each time (so its thumbnails are not cached), in 60
    # steps about 16 ms apart, wiggling sideways so every step moves.
    local targets=("-30 40" "20 60" "-50 -10" "10 -40" "-20 20" "30 10" "-40 50" "0 0")
    local x=$((cx - 92)) y=$((cy - 18)) r tx ty px py
    for r in $(seq 0 $((drags - 1))); do
        read -r tx ty <<<"${targets[$((r % ${#targets[@]}))]}"
        tx=$((cx - 92 + tx))
        ty=$((cy - 18 + ty))
        awk -v x="$x" -v y="$y" -v tx="$tx" -v ty="$ty" 'BEGIN {
            for (s = 1; s <= 60; s++) {
                f = s / 60; w = (s % 2 ? 3 : -3) * (s < 60)
                printf "%d %d\n", x + (tx - x) * f + w, y + (ty - y) * f - w
            } }' >"$work/path"
        if [ "$driver" = processes ]; then
            xdotool mousemove "$x" "$y"
            sleep 0.1
            xdotool mousedown 1
            sleep 0.05
            while read -r px py; do
                xdotool mousemove "$px" "$py"
                sleep 0.016
            done <"$work/path"
            xdotool mouseup 1
        else
            # One xdotool process for the whole drag: a process started for every step (and a
            # `sleep` between them) took the core that the UI thread woke up on.
            local chain=(mousemove "$x" "$y" sleep 0.1 mousedown 1 sleep 0.05)
            while read -r px py; do
                chain+=(mousemove "$px" "$py" sleep 0.016)
            done <"$work/path"
            xdotool "${chain[@]}" mouseup 1
        fi
        x=$tx
        y=$ty
        sleep 2.5
    done
    kill -0 "$app_pid" 2>/dev/null || { cat "$work/app-$name.log" >&2; die "the app died"; }
    thread_cpu "$app_pid" >"$work/threads-after-$name"
    # CPU each kind of thread took during the drags (from the first mousedown to 2.5 s after
    # the last release), by thread name; rayon's unnamed pool threads carry the binary's name.
    join -a 1 -a 2 -e 0 -o 0,1.2,2.2 <(sort "$work/threads-before-$name") \
        <(sort "$work/threads-after-$name") |
        awk '{ printf "%s %.0f\n", $1, ($3 - $2) / 1e6 }' >"$out_dir/threads-$name.txt"
    # The log flushes after 200 ms without frames.
    sleep 0.5
    kill "$app_pid" 2>/dev/null || true
    wait "$app_pid" 2>/dev/null || true
    app_pid=""
}

load_before=$(cut -d' ' -f1-3 /proc/loadavg)
run_one default
run_one stride1 --db "$stride1_db"
load_after=$(cut -d' ' -f1-3 /proc/loadavg)

model=$(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -1)
flags=$(grep -m1 '^flags' /proc/cpuinfo || true)
has() { case " $flags " in *" $1 "*) echo yes ;; *) echo no ;; esac; }

python3 - "$out_dir/frames-default.tsv" "$out_dir/frames-stride1.tsv" \
    "$model" "$(has avx512_vpopcntdq)" "$(has avx2)" "$(nproc)" "$load_before" "$load_after" \
    "$(date -u '+%Y-%m-%d %H:%M UTC')" "$drags" "$(basename "$bin")" "${#busy_pids[@]}" "$driver" <<'PY'
import csv, sys

paths = sys.argv[1:3]
model, vpopcnt, avx2, cores, load_before, load_after, date, drags, binary, busy, driver = sys.argv[3:14]

def rows(path):
    with open(path, newline="") as f:
        out = []
        for r in csv.DictReader(f, delimiter="\t"):
            if r["frame"] == "frame":
                continue  # a second header, if the file was appended to
            out.append(r)
        return out

def pct(values, p):
    if not values:
        return float("nan")
    v = sorted(values)
    k = min(len(v) - 1, max(0, int(round(p / 100 * (len(v) - 1)))))
    return v[k]

def analyse(path):
    fr = rows(path)
    num = lambda r, k: float(r[k]) if r[k] != "" else None
    gesture = [i for i, r in enumerate(fr) if r["gesture"] == "1"]
    ui = [num(fr[i], "ui_ms") for i in gesture]
    # prev_cpu_ms of frame i+1 is frame i's eframe CPU time (UI, tessellation and painting).
    cpu = [num(fr[i + 1], "prev_cpu_ms") for i in gesture if i + 1 < len(fr)]
    cpu = [c for c in cpu if c is not None]
    # The UI thread's own scheduler times (empty columns on systems without schedstat): on a
    # core, and ready but waiting for one, over the same frames as `cpu` (prev_* of frame i+1
    # spans frame i's start to frame i+1's), and over the UI code alone.
    sched = lambda key, idx: [v for v in (num(fr[j], key) for j in idx if j < len(fr))
                              if v is not None]
    on_core = sched("prev_run_ms", [i + 1 for i in gesture])
    wait = sched("prev_wait_ms", [i + 1 for i in gesture])
    ui_run = sched("ui_run_ms", gesture)
    ui_wait = sched("ui_wait_ms", gesture)
    # Wall time from one gesture frame's start to the next's: the frame rate the hand sees.
    interval = [num(fr[i + 1], "t_ms") - num(fr[i], "t_ms") for i in gesture
                if i + 1 < len(fr) and fr[i + 1]["gesture"] == "1"]
    # Drag releases: a release ending a run of at least 10 gesture frames (taps are shorter).
    releases = []
    run = 0
    for i, r in enumerate(fr):
        if r["release_seen"] == "1" and run >= 10:
            releases.append(i)
        run = run + 1 if r["gesture"] == "1" else 0
    res_lat, thumb_lat, search_us = [], [], []
    for i in releases:
        t_rel = num(fr[i], "t_ms")
        target = int(fr[i]["sketch_rev_end"])
        done = lambda r: num(r, "t_ms") + num(r, "ui_ms") - t_rel
        shown = next((j for j in range(i, len(fr))
                      if int(fr[j]["painted_results_rev"]) >= target), None)
        if shown is None:
            res_lat.append(float("inf"))
            thumb_lat.append(float("inf"))
            continue
        res_lat.append(done(fr[shown]))
        search_us.append(int(fr[shown]["search_us"]))
        ready = next((j for j in range(shown, len(fr)) if fr[j]["thumbs_ready"] == "1"), None)
        thumb_lat.append(done(fr[ready]) if ready is not None else float("inf"))
    counts = lambda key: [int(fr[i][key]) for i in gesture if fr[i].get(key, "") != ""]
    mean = lambda v: sum(v) / len(v) if v else float("nan")
    blank, uploaded = counts("thumbs_blank"), counts("thumbs_uploaded")
    return dict(frames=len(fr), gesture=len(gesture), ui=ui, cpu=cpu, interval=interval,
                blank_mean=mean(blank), blank_frames=sum(b > 0 for b in blank),
                uploaded_mean=mean(uploaded), missing_mean=mean(counts("thumbs_missing")),
                on_core=on_core, wait=wait, ui_run=ui_run, ui_wait=ui_wait,
                releases=len(releases),
                res=res_lat, thumb=thumb_lat, search=search_us)

a = [analyse(p) for p in paths]
fmt = lambda v: "n/a" if v != v else ("never" if v == float("inf") else f"{v:.1f}")
lst = lambda vs: ", ".join(fmt(v) for v in vs) if vs else "n/a"
print(f"CPU: {model} ({cores} cores); avx512vpopcntdq: {vpopcnt}, avx2: {avx2}")
print(f"Date: {date}; load average (1, 5, 15 min) before: {load_before}, after: {load_after}")
steps = "one xdotool process a drag" if driver == "chain" else "an xdotool process a step"
print(f"Drags per database: {drags} (60 steps each, {steps}); frames under Xvfb 1280x800, Mesa software rendering")
print(f"Binary: {binary}" + (f"; {busy} busy loops beside the app" if busy != "0" else ""))
print()
print("| | default | stride 1 |")
print("|---|---:|---:|")
row = lambda label, f: print(f"| {label} | {f(a[0])} | {f(a[1])} |")
row("frames logged (during gestures)", lambda x: f"{x['frames']} ({x['gesture']})")
for label, key in (("frame CPU, eframe (UI + tessellation + software paint), ms", "cpu"),
                   ("frame CPU, app UI code only (`app_ui`), ms", "ui"),
                   ("UI thread on a core, frame start to next frame start, ms", "on_core"),
                   ("UI thread waiting for a core, same span, ms", "wait"),
                   ("UI thread on a core during the UI code, ms", "ui_run"),
                   ("UI thread waiting for a core during the UI code, ms", "ui_wait"),
                   ("wall time between gesture frames, ms", "interval")):
    row(f"{label}: p50 / p99 / max", lambda x, k=key: " / ".join(
        fmt(f(x[k])) for f in (lambda v: pct(v, 50), lambda v: pct(v, 99),
                               lambda v: max(v) if v else float("nan"))))
row("result cards drawn without any image during gestures, per frame: mean (frames with any)",
    lambda x: f"{x['blank_mean']:.1f} ({x['blank_frames']})" if x['blank_mean'] == x['blank_mean'] else "n/a")
row("result cards drawn without their own thumbnail during gestures, per frame: mean",
    lambda x: f"{x['missing_mean']:.1f}")
row("thumbnail textures uploaded during gestures, per frame: mean",
    lambda x: f"{x['uploaded_mean']:.1f}" if x['uploaded_mean'] == x['uploaded_mean'] else "n/a")
row("drag releases found", lambda x: str(x["releases"]))
row("release → results + overlay painted, ms: median (max)",
    lambda x: f"{fmt(pct(x['res'], 50))} ({fmt(max(x['res']) if x['res'] else float('nan'))})")
row("release → thumbnails ready, ms: median (max)",
    lambda x: f"{fmt(pct(x['thumb'], 50))} ({fmt(max(x['thumb']) if x['thumb'] else float('nan'))})")
row("search time of the final result, ms: median (max)",
    lambda x: f"{fmt(pct(x['search'], 50) / 1000 if x['search'] else float('nan'))} "
              f"({fmt(max(x['search']) / 1000 if x['search'] else float('nan'))})")
print()
for name, x in zip(("default", "stride 1"), a):
    print(f"{name}: release → results, each drag (ms): {lst(x['res'])}")
    threads = paths[0 if name == "default" else 1].replace("frames-", "threads-").replace(".tsv", ".txt")
    try:
        with open(threads) as f:
            cpu = sorted((line.split() for line in f if line.strip()), key=lambda p: -int(p[1]))
        print(f"{name}: CPU during the drags by thread, ms: "
              + ", ".join(f"{c} {ms}" for c, ms in cpu if int(ms) > 0))
    except OSError:
        pass
    print(f"{name}: release → thumbnails, each drag (ms): {lst(x['thumb'])}")
PY
