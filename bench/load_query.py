#!/usr/bin/env python3
"""Load test of `kamae-builder query`: 100,000 queries in a row, one at a time, on one process.

    python3 bench/load_query.py [--db assets/default.kamae] [--builder target/release/kamae-builder]
                                [--queries 100000] [--seed 6] [--json OUT.json]

Queries are random and degenerate sketches: full and partial random sketches, all joints at one
point, huge and tiny coordinates (1e30, 1e-30, mixed), coordinates past the accepted 1e30,
numbers JSON cannot hold (1e400), one joint, repeated joints, unknown joint names, missing and
unknown fields, wrong types, odd `k` and `tolerance`, deep nesting, very long lines (100 KB and
past the 1 MiB line limit), invalid UTF-8, and non-JSON. Each query is written and its answer
read before the next (lock step), so the wall-clock time of each is its real latency.

Checks: the process never dies; every query gets exactly one line that is JSON with `results` or
`error` (never both); results hold only numbers where numbers belong; memory does not grow
(VmRSS from /proc/PID/status, sampled after loading, after a warm-up of 1,000 queries and every
10,000 after). Prints p50/p99/max of the `micros` field (the search itself) and of the wall clock
(search, overlay, JSON and the pipe), overall and per kind. Exits non-zero on any failure.
Standard library only.
"""

import argparse
import json
import math
import os
import random
import subprocess
import sys
import time

JOINTS = [
    "pelvis", "neck", "right_elbow", "right_wrist", "left_elbow",
    "left_wrist", "right_knee", "right_ankle", "left_knee", "left_ankle",
]
WARMUP = 1000
SAMPLE_EVERY = 10_000
MAX_LINE_BYTES = 1 << 20


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return -1


def fmt(x):
    """A JSON number as Python writes it, keeping 1e30-style exponents."""
    return repr(float(x)) if isinstance(x, float) else str(x)


def sketch_line(points, k=None, tolerance=None, extra=""):
    parts = [f'"{name}": [{fmt(x)}, {fmt(y)}]' for name, (x, y) in points]
    line = '{"joints": {' + ", ".join(parts) + "}"
    if k is not None:
        line += f', "k": {k}'
    if tolerance is not None:
        line += f', "tolerance": {fmt(tolerance)}'
    return line + extra + "}"


def random_figure(rng, scale=200.0, centre=(400.0, 300.0)):
    """A plausible stick figure: torso, arms and legs around a centre, randomly bent."""
    cx, cy = centre
    pelvis = (cx + rng.gauss(0, 5), cy + scale * 0.3)
    neck = (pelvis[0] + rng.gauss(0, 0.2) * scale, pelvis[1] - scale * rng.uniform(0.4, 0.6))
    pts = {"pelvis": pelvis, "neck": neck}

    def limb(start, length, name1, name2):
        a1 = rng.uniform(0, 2 * math.pi)
        a2 = a1 + rng.uniform(-1.5, 1.5)
        mid = (start[0] + length * math.cos(a1), start[1] + length * math.sin(a1))
        end = (mid[0] + length * math.cos(a2), mid[1] + length * math.sin(a2))
        pts[name1], pts[name2] = mid, end

    limb(neck, 0.28 * scale, "right_elbow", "right_wrist")
    limb(neck, 0.28 * scale, "left_elbow", "left_wrist")
    limb(pelvis, 0.4 * scale, "right_knee", "right_ankle")
    limb(pelvis, 0.4 * scale, "left_knee", "left_ankle")
    return [(n, pts[n]) for n in JOINTS]


def scaled_figure(rng, s):
    """A random figure centred on 0 whose largest coordinate has magnitude |s|."""
    fig = random_figure(rng, 200.0, (0.0, 0.0))
    m = max(max(abs(x), abs(y)) for _, (x, y) in fig)
    return [(n, (x / m * s, y / m * s)) for n, (x, y) in fig]


def make_query(rng, i):
    """(kind, line bytes, expected answer kind: 'results', 'error' or None for either)."""
    r = rng.random()
    if r < 0.30:
        return "random full", sketch_line(random_figure(rng), k=rng.choice([1, 5, 20, 50])), "results"
    if r < 0.45:
        fig = random_figure(rng)
        n = rng.randint(2, 9)
        return "random partial", sketch_line(rng.sample(fig, n), k=20), "results"
    if r < 0.50:
        fig = random_figure(rng)
        return "random tolerance", sketch_line(fig, k=20, tolerance=rng.choice([0.01, 0.05, 0.2, 1.0, 100.0])), "results"
    if r < 0.54:
        p = (rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3))
        n = rng.randint(2, 10)
        return "all at one point", sketch_line([(j, p) for j in JOINTS[:n]], k=20), "results"
    if r < 0.58:
        return "huge 1e30", sketch_line(scaled_figure(rng, rng.choice([1e30, -1e30, 1e29])), k=20), "results"
    if r < 0.62:
        return "tiny 1e-30", sketch_line(scaled_figure(rng, rng.choice([1e-30, -1e-30, 1e-35])), k=20), "results"
    if r < 0.64:
        fig = random_figure(rng)
        mixed = [(n, (rng.choice([1e30, -1e30, 1e-30, 0.0, x]), rng.choice([1e30, 1e-30, -1e-30, y]))) for n, (x, y) in fig]
        return "mixed huge and tiny", sketch_line(mixed, k=20), "results"
    if r < 0.66:
        fig = random_figure(rng)
        j = rng.randrange(10)
        fig[j] = (fig[j][0], (3.4e38, rng.choice([0.0, 1e38])))
        return "past 1e30", sketch_line(fig, k=20), "error"
    if r < 0.67:
        return "1e400 (not a JSON f64)", '{"joints": {"neck": [1e400, 0], "pelvis": [0, 0]}}', "error"
    if r < 0.70:
        j = rng.choice(JOINTS)
        return "one joint", sketch_line([(j, (rng.uniform(0, 800), rng.uniform(0, 600)))], k=20), "results"
    if r < 0.73:
        fig = random_figure(rng)
        rep = fig + [fig[rng.randrange(10)] for _ in range(rng.randint(1, 30))]
        rng.shuffle(rep)
        return "repeated joints", sketch_line(rep, k=20), "results"
    if r < 0.75:
        fig = random_figure(rng)
        fig[rng.randrange(10)] = (rng.choice(["nose", "Pelvis", "left-knee", "", "neck ", "\u00e9paule"]), (1, 2))
        return "unknown joint", sketch_line(fig), "error"
    if r < 0.77:
        return "no joints field", rng.choice(['{"k": 5}', "{}", '{"tolerance": 0.1}']), "error"
    if r < 0.79:
        return "unknown field", sketch_line(random_figure(rng), extra=', "colour": "red"'), "error"
    if r < 0.83:
        bad = rng.choice([
            '{"joints": [1, 2]}', '{"joints": "neck"}', '{"joints": {"neck": [1]}}',
            '{"joints": {"neck": [1, 2, 3]}}', '{"joints": {"neck": ["1", 2]}}',
            '{"joints": {"neck": {"x": 1, "y": 2}}}', '{"joints": {"neck": true}}',
            '{"joints": {}, "k": -1}', '{"joints": {}, "k": 1.5}', '{"joints": {}, "k": "5"}',
            '{"joints": {}, "k": 10001}', '{"joints": {}, "k": 1e300}',
            '{"joints": {}, "tolerance": -0.1}', '{"joints": {}, "tolerance": "a"}',
            '{"joints": {}, "tolerance": null}', '[1, 2]', '"text"', "42", "null",
        ])
        return "wrong types", bad, "error"
    if r < 0.85:
        return "k extremes", sketch_line(random_figure(rng), k=rng.choice([0, 1000, 10_000])), "results"
    if r < 0.87:
        return "not JSON", rng.choice(["not json", "{", '{"joints": {"neck": [1, 2]}', "}{", "\t"]).replace("\t", "{\t"), "error"
    if r < 0.88:
        depth = rng.choice([200, 5000])
        return "deep nesting", '{"joints": ' + "[" * depth + "]" * depth + "}", "error"
    if r < 0.885:
        return "invalid UTF-8", b'{"joints": {"neck": [1, 2], "\xff\xfe": [3, 4]}}', "error"
    if r < 0.89:
        pad = " " * rng.choice([30_000, 300_000])  # three times: up to 900 KB, under the limit
        return "long line (padded)", sketch_line(random_figure(rng), k=5).replace(", ", "," + pad, 3), "results"
    if r < 0.8905:
        return "line over 1 MiB", '{"joints": {' + " " * (MAX_LINE_BYTES + 10) + "}}", "error"
    fig = random_figure(rng)
    return "CRLF", sketch_line(fig, k=5) + "\r", "results"


def percentile(values, p):
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, int(round(p / 100.0 * (len(s) - 1))))]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--db", default="assets/default.kamae")
    ap.add_argument("--builder", default=os.environ.get("KAMAE_BUILDER", "target/release/kamae-builder"))
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--json", help="write the numbers to this file")
    args = ap.parse_args()

    rng = random.Random(args.seed)
    proc = subprocess.Popen([args.builder, "query", args.db], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    stdin, stdout = proc.stdin, proc.stdout
    failures = []

    # Wait for the database to load: the first answer comes only after it.
    started = time.monotonic()
    stdin.write(b'{"joints": {"neck": [0, 0], "pelvis": [0, 1]}}\n')
    stdin.flush()
    first = stdout.readline()
    load_s = time.monotonic() - started
    if not first:
        sys.exit(f"the query process gave no answer: {proc.stderr.read().decode(errors='replace')}")
    samples = [(0, rss_kib(proc.pid))]

    stats = {}  # kind -> dict(n, results, errors, micros[], wall[])
    micros_all, wall_all = [], []
    answered = errors = 0
    for i in range(1, args.queries + 1):
        kind, line, expect = make_query(rng, i)
        data = line if isinstance(line, bytes) else line.encode()
        t0 = time.perf_counter()
        stdin.write(data + b"\n")
        stdin.flush()
        answer = stdout.readline()
        wall_us = (time.perf_counter() - t0) * 1e6
        if not answer:
            failures.append(f"query {i} ({kind}): the process closed its output (exit {proc.poll()})")
            break
        s = stats.setdefault(kind, {"n": 0, "results": 0, "errors": 0, "micros": [], "wall": []})
        s["n"] += 1
        s["wall"].append(wall_us)
        wall_all.append(wall_us)
        try:
            v = json.loads(answer)
        except ValueError as e:
            failures.append(f"query {i} ({kind}): answer is not JSON ({e}): {answer[:200]!r}")
            continue
        if ("results" in v) == ("error" in v):
            failures.append(f"query {i} ({kind}): neither results nor error: {answer[:200]!r}")
            continue
        if "results" in v:
            answered += 1
            s["results"] += 1
            s["micros"].append(v["micros"])
            micros_all.append(v["micros"])
            for r in v["results"]:
                for name, xy in r["joints2d"].items():
                    if not all(isinstance(c, (int, float)) for c in xy):
                        failures.append(f"query {i} ({kind}): joint {name} laid at {xy}")
            if expect == "error":
                failures.append(f"query {i} ({kind}): expected an error, got results: {data[:200]!r}")
        else:
            errors += 1
            s["errors"] += 1
            if expect == "results":
                failures.append(f"query {i} ({kind}): expected results, got {v['error'][:200]}")
        if i == WARMUP or i % SAMPLE_EVERY == 0:
            samples.append((i, rss_kib(proc.pid)))
        if len(failures) > 50:
            break
    if samples[-1][0] != i:
        samples.append((i, rss_kib(proc.pid)))
    total_s = time.monotonic() - started
    stdin.close()
    code = proc.wait(timeout=60)
    stderr = proc.stderr.read().decode(errors="replace")
    if code != 0:
        failures.append(f"the query process exited with {code}: {stderr[-2000:]}")

    warm = dict(samples).get(WARMUP, samples[0][1])
    end = samples[-1][1]
    print(f"database: {args.db} (first answer after {load_s:.2f} s)")
    print(f"queries: {i:,} sent; {answered:,} answered with results, {errors:,} with errors; "
          f"process exit {code}; {total_s:.1f} s in all")
    print("RSS (KiB) after N queries: " + ", ".join(f"{n:,}: {kib:,}" for n, kib in samples))
    print(f"RSS growth from query {WARMUP:,} to the end: {end - warm:+,} KiB")
    print(f"micros (search): p50 {percentile(micros_all, 50):,.0f} us, p99 {percentile(micros_all, 99):,.0f} us, "
          f"max {max(micros_all, default=0):,} us")
    print(f"wall clock per query: p50 {percentile(wall_all, 50):,.0f} us, p99 {percentile(wall_all, 99):,.0f} us, "
          f"max {max(wall_all, default=0):,.0f} us")
    print(f"{'kind':26} {'n':>7} {'results':>8} {'errors':>7} {'micros p50':>11} {'p99':>8} {'wall p50':>9} {'p99':>8}")
    for kind, s in sorted(stats.items(), key=lambda kv: -kv[1]["n"]):
        print(f"{kind:26} {s['n']:>7,} {s['results']:>8,} {s['errors']:>7,} "
              f"{percentile(s['micros'], 50):>11,.0f} {percentile(s['micros'], 99):>8,.0f} "
              f"{percentile(s['wall'], 50):>9,.0f} {percentile(s['wall'], 99):>8,.0f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({
                "db": args.db, "queries": i, "answered": answered, "errors": errors, "exit": code,
                "rss_kib": samples, "rss_growth_kib_after_warmup": end - warm,
                "micros_p50": percentile(micros_all, 50), "micros_p99": percentile(micros_all, 99),
                "wall_us_p50": percentile(wall_all, 50), "wall_us_p99": percentile(wall_all, 99),
                "kinds": {k: {kk: vv for kk, vv in s.items() if kk in ("n", "results", "errors")} for k, s in stats.items()},
                "failures": failures,
            }, f, indent=1)
    # Memory: the line buffer may keep up to 1 MiB after the longest line; anything beyond a few
    # MiB over the run would be a leak.
    if end - warm > 4096:
        failures.append(f"RSS grew by {end - warm} KiB after the warm-up")
    if failures:
        print(f"\n{len(failures)} FAILURES:")
        for f in failures[:50]:
            print("  " + f)
        sys.exit(1)
    print("no failures")


if __name__ == "__main__":
    main()
