#!/usr/bin/env python3
"""Prints the medians of the last `cargo bench -p kamae-core` run as a Markdown table.

    python3 bench/criterion_table.py [CRITERION_DIR [GROUP ...]]

CRITERION_DIR defaults to target/criterion, the groups to those of core/benches/search.rs.

Reads criterion's `new/estimates.json` and `new/benchmark.json` under each benchmark folder;
standard library only.
"""

import json
import sys
from pathlib import Path


def fmt_time(ns):
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("us", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}"
    return f"{ns:.3g} ns"


def main():
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "target/criterion")
    groups = sys.argv[2:] or ["search", "bandwidth", "kernels", "threads", "histogram"]
    rows = []
    for est in sorted(root.glob("**/new/estimates.json")):
        bench = json.loads((est.parent / "benchmark.json").read_text())
        if bench["group_id"] not in groups:
            continue
        e = json.loads(est.read_text())
        median = e["median"]["point_estimate"]
        lo = e["median"]["confidence_interval"]["lower_bound"]
        hi = e["median"]["confidence_interval"]["upper_bound"]
        thr = bench.get("throughput") or {}
        if "Elements" in thr:
            rate = f"{thr['Elements'] / median:.3g} G features/s"
        elif "Bytes" in thr:
            rate = f"{thr['Bytes'] / median:.3g} GB/s"
        else:
            rate = ""
        rows.append((bench["full_id"], fmt_time(median), f"{fmt_time(lo)} .. {fmt_time(hi)}", rate))
    print("| benchmark | median | 95% interval of the median | throughput |")
    print("|---|---|---|---|")
    rows.sort(key=lambda r: groups.index(r[0].split("/")[0]))
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
