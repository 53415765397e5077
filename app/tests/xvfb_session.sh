# Sourced by app/tests/e2e.sh and bench/app_latency.sh: a virtual X screen for the real app.
#
# start_xvfb DISPLAY_NUMBER WxH WORK_DIR starts Xvfb on that display at that size (24-bit),
# sets `xvfb_pid` (for the caller's cleanup) and DISPLAY, waits until the server answers, keeps
# the app off any Wayland compositor and gives winit a runtime folder under WORK_DIR. Needs the
# caller's `log` function.
start_xvfb() {
    local display_number="$1" size="$2" work="$3"
    log "starting Xvfb :$display_number"
    Xvfb ":$display_number" -screen 0 "${size}x24" -nolisten tcp >"$work/xvfb.log" 2>&1 &
    xvfb_pid=$!
    export DISPLAY=":$display_number"
    for _ in $(seq 50); do
        xdotool getmouselocation >/dev/null 2>&1 && break
        sleep 0.1
    done
    unset WAYLAND_DISPLAY
    export XDG_RUNTIME_DIR="$work/runtime"
    mkdir -p -m 700 "$XDG_RUNTIME_DIR"
}
