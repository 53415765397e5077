#!/usr/bin/env bash
# End-to-end test of the real `kamae` binary: start it under Xvfb, tap the ten joints of a stick
# figure with xdotool, drag one, save a screenshot, and check the status file the app writes after
# each search (KAMAE_STATUS_FILE): ten joints placed and at least one result shown.
#
# Usage: bash app/tests/e2e.sh            (from anywhere in the repository)
# Env:   KAMAE_E2E_SCREENSHOT  where to save the screenshot (default target/e2e/kamae-e2e.png)
#        KAMAE_E2E_NO_BUILD=1  use the already built binary
#        KAMAE_E2E_DISPLAY     X display number to use (default 99)
#        KAMAE_E2E_BIN         the binary to test (default target/e2e/kamae)
#        KAMAE_E2E_ARGS        extra arguments for the app (e.g. "--synthetic 200000")
#        KAMAE_E2E_DRAG_STEPS  pointer moves in the joint drag (default 6; more to measure)
#        KAMAE_E2E_SCREEN      the X screen, WxH (default 1280x800); the app's window is opened at
#                              that size
#        KAMAE_E2E_FAST_TAPS=1 the fast-tap run instead: ten taps with 20 ms presses, 100 ms
#                              apart, in one xdotool command chain (separate xdotool processes
#                              would stretch the presses), must place all ten joints within 2 px
#                              of the taps; 500 ms later, with the pointer still, the sketch
#                              revision, the painted one and the painted results' one must be
#                              equal; then a drag of 60 steps and a screenshot
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$repo"
target_dir="${CARGO_TARGET_DIR:-$repo/target}"
out_dir="$target_dir/e2e"
mkdir -p "$out_dir"
screenshot="${KAMAE_E2E_SCREENSHOT:-$out_dir/kamae-e2e.png}"
display_number="${KAMAE_E2E_DISPLAY:-99}"
screen_size="${KAMAE_E2E_SCREEN:-1280x800}"
fast_taps="${KAMAE_E2E_FAST_TAPS:-0}"
if [ "$fast_taps" = 1 ]; then
    screenshot="${KAMAE_E2E_SCREENSHOT:-$out_dir/kamae-e2e-fast-taps-$screen_size.png}"
fi

log() { echo "e2e: $*"; }

# Tools: Xvfb, xdotool, ImageMagick's import, Mesa's software GL driver (the app paints with GL).
need=()
command -v Xvfb >/dev/null || need+=(xvfb)
command -v xdotool >/dev/null || need+=(xdotool)
command -v import >/dev/null || need+=(imagemagick)
ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1 || need+=(libgl1-mesa-dri libegl1)
if [ ${#need[@]} -gt 0 ]; then
    log "installing ${need[*]}"
    if [ "$(id -u)" = 0 ]; then
        DEBIAN_FRONTEND=noninteractive apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
    else
        log "missing tools (${need[*]}) and not root: install them first"
        exit 1
    fi
fi

if [ "${KAMAE_E2E_NO_BUILD:-0}" != 1 ]; then
    log "building kamae (profile e2e)"
    cargo build --profile e2e -p kamae
fi
bin="${KAMAE_E2E_BIN:-$target_dir/e2e/kamae}"
[ -x "$bin" ] || { log "no binary at $bin"; exit 1; }

work="$(mktemp -d)"
status="$work/status.json"
state="$work/state.json"
app_pid=""
xvfb_pid=""
cleanup() {
    [ -n "$app_pid" ] && kill "$app_pid" 2>/dev/null || true
    cp "$work/app.log" "$out_dir/kamae-e2e.log" 2>/dev/null || true
    [ -n "$xvfb_pid" ] && kill "$xvfb_pid" 2>/dev/null || true
    wait 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT

# shellcheck source=xvfb_session.sh
source "$repo/app/tests/xvfb_session.sh"
start_xvfb "$display_number" "$screen_size" "$work"
export KAMAE_STATUS_FILE="$status" KAMAE_STATE_FILE="$state"
log "starting $bin"
# shellcheck disable=SC2086
"$bin" --window-size "$screen_size" ${KAMAE_E2E_ARGS:-} >"$work/app.log" 2>&1 &
app_pid=$!

# The status file's fields, flattened: `field name` prints its value.
field() {
    tr -d ' \n' <"$status" | sed -n "s/.*\"$1\":\([^,}]*\).*/\1/p"
}
canvas_rect() {
    tr -d ' \n' <"$status" | sed -n 's/.*"canvas_rect":\[\([^]]*\)\].*/\1/p'
}

# Wait for the first status, then nudge the pointer over the window (a frame) and wait until the
# canvas rect is stable: the window may still be settling its size.
for _ in $(seq 300); do
    [ -s "$status" ] && [ -n "$(canvas_rect)" ] && break
    kill -0 "$app_pid" 2>/dev/null || { cat "$work/app.log"; log "the app exited"; exit 1; }
    sleep 0.1
done
[ -s "$status" ] || { cat "$work/app.log"; log "no status file after 30 s"; exit 1; }
rect=""
screen_w=${screen_size%x*}
screen_h=${screen_size#*x}
for _ in $(seq 40); do
    # Over the status bar, at the bottom middle of the screen: a frame, and no tap.
    xdotool mousemove $((screen_w / 2)) $((screen_h - 10))
    sleep 0.3
    xdotool mousemove $((screen_w / 2 + 10)) $((screen_h - 8))
    sleep 0.4
    now=$(canvas_rect)
    w=$(echo "$now" | awk -F, '{print $3 - $1}')
    if [ "$now" = "$rect" ] && awk -v w="$w" 'BEGIN { exit !(w > 100) }'; then
        break
    fi
    rect="$now"
done
cx=$(echo "$rect" | awk -F, '{printf "%d", ($1 + $3) / 2}')
cy=$(echo "$rect" | awk -F, '{printf "%d", ($2 + $4) / 2}')
log "canvas $rect, centre $cx,$cy"

# A stick figure reaching up with its left arm, in input order: neck, pelvis, right elbow,
# right wrist, left elbow, left wrist, right knee, right ankle, left knee, left ankle. Offsets
# in logical pixels from the canvas centre (the app runs at 1 pixel per point under Xvfb).
joints=(
    "0 -150" "6 20" "-62 -92" "-92 -18" "58 -200" "84 -270"
    "-38 120" "-52 236" "44 112" "86 224"
)
# The status file's joints_pt lists the joints in the library's order (pelvis, neck, then as
# above): the index there of each joint tapped above, in tap order.
status_index=(1 0 2 3 4 5 6 7 8 9)

if [ "$fast_taps" = 1 ]; then
    chain=()
    for xy in "${joints[@]}"; do
        read -r dx dy <<<"$xy"
        chain+=(mousemove $((cx + dx)) $((cy + dy)) mousedown 1 sleep 0.02 mouseup 1 sleep 0.1)
    done
    xdotool "${chain[@]}"
    sleep 0.5
    placed=$(field joints_placed)
    revisions="$(field sketch_revision) $(field painted_revision) $(field painted_results_revision)"
    log "fast taps at $screen_size: joints_placed=$placed; sketch, painted and painted results revisions $revisions"
    positions=$(tr -d ' \n' <"$status" | sed -n 's/.*"joints_pt":\[\(.*\)\]\].*/\1]/p')
    failed=0
    for i in "${!joints[@]}"; do
        read -r dx dy <<<"${joints[$i]}"
        at=$(echo "$positions" | tr -d '[' | tr ']' '\n' | sed 's/^,//' | sed -n "$((status_index[i] + 1))p")
        if ! awk -v at="$at" -v x=$((cx + dx)) -v y=$((cy + dy)) 'BEGIN {
            n = split(at, p, ","); if (n != 2) exit 1;
            d = sqrt((p[1] - x) ^ 2 + (p[2] - y) ^ 2); exit !(d <= 2) }'; then
            log "FAIL: tap $((i + 1)) at $((cx + dx)),$((cy + dy)) placed its joint at [$at]"
            failed=1
        fi
    done
    read -r sketch_rev painted_rev results_rev <<<"$revisions"
    if [ "$placed" != 10 ]; then
        log "FAIL: expected 10 joints placed by the fast taps, got $placed"
        failed=1
    fi
    if [ -z "$sketch_rev" ] || [ "$sketch_rev" != "$painted_rev" ] || [ "$sketch_rev" != "$results_rev" ]; then
        log "FAIL: 500 ms after the last tap the screen shows an older state (revisions $revisions)"
        failed=1
    fi
    # A drag of 60 steps of the right wrist, recorded in the status file's frame times.
    xdotool mousemove $((cx - 92)) $((cy - 18)) mousedown 1 sleep 0.1
    drag=()
    for step in $(seq 60); do
        k=$(( (step - 1) % 12 < 6 ? (step - 1) % 12 + 1 : 12 - (step - 1) % 12 ))
        drag+=(mousemove $((cx - 92 - k * 4)) $((cy - 18 + k * 6)) sleep 0.016)
    done
    xdotool "${drag[@]}" mouseup 1
    sleep 0.5
    import -window root "$screenshot"
    log "screenshot saved to $screenshot"
    log "drag of 60 steps: drag_frame_cpu_ms_max=$(field drag_frame_cpu_ms_max) frame_cpu_ms=$(field frame_cpu_ms) search_micros=$(field search_micros)"
    kill -0 "$app_pid" 2>/dev/null || { cat "$work/app.log"; log "the app died"; exit 1; }
    [ "$(field joints_placed)" = 10 ] || { log "FAIL: the drag changed the joint count"; failed=1; }
    if [ "$failed" = 0 ]; then
        log "1 passed, 0 failed"
        exit 0
    fi
    log "0 passed, 1 failed"
    exit 1
fi

# Waits up to 3 s for the status to show at least $1 joints placed.
wait_for_joints() {
    for _ in $(seq 30); do
        [ "$(field joints_placed)" -ge "$1" ] 2>/dev/null && return 0
        sleep 0.1
    done
    return 1
}
n=0
for xy in "${joints[@]}"; do
    read -r dx dy <<<"$xy"
    n=$((n + 1))
    xdotool mousemove $((cx + dx)) $((cy + dy))
    sleep 0.15
    xdotool click 1
    sleep 0.3
    if ! wait_for_joints "$n"; then
        # An X event can get lost under load; one retry, said out loud.
        log "tap $n at $dx,$dy did not place a joint; tapping again"
        xdotool mousemove $((cx + dx)) $((cy + dy))
        sleep 0.15
        xdotool click 1
        wait_for_joints "$n" || log "tap $n still did not place a joint"
    fi
done
# Drag the right wrist a little: press, move in steps, release.
xdotool mousemove $((cx - 92)) $((cy - 18))
sleep 0.15
xdotool mousedown 1
sleep 0.2
drag_steps="${KAMAE_E2E_DRAG_STEPS:-6}"
for step in $(seq "$drag_steps"); do
    # Back and forth along a short path, so long drags stay on the canvas.
    k=$(( (step - 1) % 12 < 6 ? (step - 1) % 12 + 1 : 12 - (step - 1) % 12 ))
    xdotool mousemove $((cx - 92 - k * 4)) $((cy - 18 + k * 6))
    sleep 0.05
done
xdotool mouseup 1
sleep 0.5
# Open the best result's 3D view: tap the middle of the first card, where the status file says
# it is (logical points; the window here has one pixel per point), and check it opened.
first_card() {
    tr -d ' \n' <"$status" | sed -n 's/.*"first_result_rect":\[\([^]]*\)\].*/\1/p'
}
card="$(first_card)"
[ -n "$card" ] || { log "FAIL: the status file has no first result card"; exit 1; }
card_x=$(echo "$card" | awk -F, '{printf "%d", ($1 + $3) / 2}')
card_y=$(echo "$card" | awk -F, '{printf "%d", ($2 + $4) / 2}')
xdotool mousemove "$card_x" "$card_y"
sleep 0.15
xdotool click 1
sleep 0.8
opened=$(field viewer_pose)
if [ -z "$opened" ] || [ "$opened" = null ]; then
    log "FAIL: tapping the first result card at $card_x,$card_y did not open its 3D view"
    exit 1
fi
log "the first result's 3D view is open (pose $opened)"
# Orbit the 3D view (the right half of the central area) a little.
vx=$(echo "$rect" | awk -F, '{printf "%d", $1 + 0.75 * ($3 - $1)}')
vy=$(echo "$rect" | awk -F, '{printf "%d", ($2 + $4) / 2}')
xdotool mousemove "$vx" "$vy"
sleep 0.15
xdotool mousedown 1
sleep 0.1
for step in 1 2 3 4 5 6 7 8; do
    xdotool mousemove $((vx - step * 7)) $((vy - step * 2))
    sleep 0.05
done
xdotool mouseup 1
sleep 0.3
xdotool mousemove 1270 790
sleep 1.5

import -window root "$screenshot"
log "screenshot saved to $screenshot"

placed=$(field joints_placed)
shown=$(field results_shown)
micros=$(field search_micros)
frame_ms=$(field frame_cpu_ms)
drag_ms=$(field drag_frame_cpu_ms_max)
log "status: joints_placed=$placed results_shown=$shown search_micros=$micros frame_cpu_ms=$frame_ms drag_frame_cpu_ms_max=$drag_ms"
kill -0 "$app_pid" 2>/dev/null || { cat "$work/app.log"; log "the app died"; exit 1; }
if [ "$placed" != 10 ]; then
    log "FAIL: expected 10 joints placed, got $placed"
    exit 1
fi
if [ -z "$shown" ] || [ "$shown" -lt 1 ]; then
    log "FAIL: no results shown"
    exit 1
fi
log "1 passed, 0 failed"
