#!/usr/bin/env python3
"""Kamae's bitset search side by side with FAISS IndexBinaryFlat, on the same codes, in one run.

    python3 bench/faiss_compare.py [--sizes 13827,1200000,10000000]

Makes its own virtual environment (bench/.venv, with faiss-cpu and numpy) on first use and
re-runs itself inside it. Then, for each size:

1. `cargo run --release -p kamae-core --example bench_codes` writes the benchmarks' synthetic
   codes (90 bits, padded to 128) and times Kamae on them: `features` (like for like: one
   feature per pose, top 100 features, no histogram), `features+hist`, and `poses` (the real
   search: top 100 distinct poses of 24 views, with the histogram).
2. FAISS IndexBinaryFlat on the same codes, d=128 and d=96 (the pad bits are 0 in codes and
   query, so Hamming distance = 90 - Kamae's full-query score), one query, k=100, on 1 and 2
   OpenMP threads. Its top 100 is checked against Kamae's.
3. FAISS has no masks, so a partial (6-joint) query needs the database re-encoded with the mask
   (codes & mask, a new index) before it can search; the script times that re-encode + add +
   search, and the search alone on a database already re-encoded for that one mask.

Times are medians of repeated single-query searches, in microseconds; the FAISS times include
the Python call (measured separately on a one-code index and printed as `call overhead`).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import venv
from pathlib import Path

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
VENV = BENCH / ".venv"
K = 100


def ensure_venv():
    """Re-runs this script inside bench/.venv, creating it first if needed."""
    if Path(sys.prefix).resolve() == VENV.resolve():
        return
    python = VENV / "bin" / "python"
    if not python.exists():
        print(f"creating {VENV} (faiss-cpu, numpy)", file=sys.stderr)
        venv.create(VENV, with_pip=True)
        subprocess.run(
            [str(python), "-m", "pip", "install", "--quiet", "faiss-cpu", "numpy"], check=True
        )
    os.execv(str(python), [str(python), __file__, *sys.argv[1:]])


def timed(reps, fn):
    """Median and minimum over `reps` calls of `fn`, in microseconds."""
    times = []
    for _ in range(reps):
        t = time.perf_counter_ns()
        fn()
        times.append((time.perf_counter_ns() - t) / 1e3)
    times.sort()
    return times[len(times) // 2], times[0]


def main():
    ensure_venv()
    import faiss
    import numpy as np

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="13827,1200000,10000000")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]

    with tempfile.TemporaryDirectory(prefix="kamae-faiss-") as tmp:
        tmp = Path(tmp)
        cmd = ["cargo", "run", "--quiet", "--release", "-p", "kamae-core", "--example",
               "bench_codes", "--", str(tmp), *map(str, sizes)]
        print("$", " ".join(cmd[:-len(sizes) - 1]), "<tmp>", *map(str, sizes), file=sys.stderr)
        out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout
        kamae = [json.loads(line) for line in out.splitlines() if line.startswith("{")]

        q = np.fromfile(tmp / "queries.bin", dtype=np.uint8).reshape(4, 16)
        full_code, full_mask, six_code, six_mask = q
        assert full_mask[:12].tolist() == [255] * 11 + [3] and not full_mask[12:].any()

        print(f"faiss {faiss.__version__}, numpy {np.__version__}, "
              f"omp max threads {faiss.omp_get_max_threads()}")
        rows = []
        for n in sizes:
            codes = np.fromfile(tmp / f"codes-{n}.bin", dtype=np.uint8).reshape(n, 16)
            reps = max(15, min(2000, 300_000_000 // n))
            for d in (128, 96):
                index = faiss.IndexBinaryFlat(d)
                index.add(np.ascontiguousarray(codes[:, : d // 8]))
                query = np.ascontiguousarray(full_code[None, : d // 8])
                for threads in (1, 2):
                    faiss.omp_set_num_threads(threads)
                    med, mn = timed(reps, lambda: index.search(query, K))
                    rows.append((n, "full", f"FAISS d={d}", threads, med, mn))
                if d == 128:
                    dist, ids = index.search(query, K)
                    want = [tuple(map(int, l.split())) for l in
                            (tmp / f"top-{n}.txt").read_text().split("\n") if l]
                    scores = sorted((90 - int(x) for x in dist[0]), reverse=True)
                    assert scores == [s for _, s in want], f"top-{K} scores differ at {n}"
                    cut = want[-1][1]
                    same = {f for f, s in want if s > cut} <= set(map(int, ids[0]))
                    print(f"n={n}: FAISS and Kamae agree on the top-{K} scores "
                          f"(best {scores[0]}, {K}th {scores[-1]}); "
                          f"features above the cut {'identical' if same else 'DIFFER'}")
                del index

            # Partial query: FAISS has no mask, so re-encode the database for it.
            faiss.omp_set_num_threads(1)
            mask = six_mask[None, :]
            pquery = np.ascontiguousarray((six_code & six_mask)[None, :])

            def reencode_and_search():
                masked = np.bitwise_and(codes, mask)
                idx = faiss.IndexBinaryFlat(128)
                idx.add(masked)
                return idx.search(pquery, K)

            preps = max(5, min(200, 30_000_000 // n))
            med, mn = timed(preps, reencode_and_search)
            rows.append((n, "6-joint", "FAISS re-encode+add+search", 1, med, mn))
            idx = faiss.IndexBinaryFlat(128)
            idx.add(np.bitwise_and(codes, mask))
            med, mn = timed(reps, lambda: idx.search(pquery, K))
            rows.append((n, "6-joint", "FAISS search only (pre-encoded)", 1, med, mn))
            del idx, codes

        faiss.omp_set_num_threads(1)
        tiny = faiss.IndexBinaryFlat(128)
        tiny.add(np.zeros((1, 16), dtype=np.uint8))
        overhead, _ = timed(20000, lambda: tiny.search(full_code[None, :], 1))

        for r in kamae:
            rows.append((r["n"], r["query"], f"Kamae {r['case']}", r["threads"],
                         r["median_us"], r["min_us"]))
        rows.sort(key=lambda r: (r[0], r[1] != "full", r[2], r[3]))
        print(f"\nFAISS call overhead (1-code index, 1 query): {overhead:.1f} us\n")
        print("| N | query | engine / case | threads | median us | min us |")
        print("|---|---|---|---|---|---|")
        for n, query, case, threads, med, mn in rows:
            print(f"| {n:,} | {query} | {case} | {threads} | {med:,.1f} | {mn:,.1f} |")

        print()
        for n in sizes:
            def get(case, query="full", threads=1):
                return next(r[4] for r in rows if r[0] == n and r[1] == query and r[2] == case
                            and r[3] == threads)
            f128 = get("FAISS d=128")
            kf = get("Kamae features")
            kp = get("Kamae poses")
            kp2 = get("Kamae poses", threads=2)
            p = get("FAISS re-encode+add+search", "6-joint")
            k6 = get("Kamae poses", "6-joint")
            kf2 = get("Kamae features", threads=2)
            faiss_best = min(f128, get("FAISS d=128", threads=2))
            read = next(r for r in rows
                        if r[0] == n and r[2].startswith("Kamae read of") and r[3] == 1)
            read2 = next((r for r in rows
                          if r[0] == n and r[2].startswith("Kamae read of") and r[3] == 2), None)
            print(f"n={n:,}: full like-for-like FAISS d=128 {f128:,.1f} us vs Kamae features "
                  f"{kf:,.1f} us ({f128 / kf:.1f}x); two threads: Kamae {kf2:,.1f} us vs "
                  f"FAISS's faster of 1 and 2 threads {faiss_best:,.1f} us "
                  f"({faiss_best / kf2:.1f}x); the scanned words alone read in {read[4]:,.1f} us "
                  f"({read[2][len('Kamae read of the scanned words '):]}); Kamae grouped poses "
                  f"{kp:,.1f} us (2 threads {kp2:,.1f}); 6-joint FAISS re-encode {p:,.1f} us vs "
                  f"Kamae {k6:,.1f} us ({p / k6:.0f}x)")
            if read2 is not None:
                # The best any scan could do on two threads, against FAISS: where it is under
                # the goal's ratio, the memory's bandwidth bounds the goal.
                print(f"    two threads read the scanned words in {read2[4]:,.1f} us "
                      f"({read2[2][len('Kamae read of the scanned words '):]}): at most "
                      f"{faiss_best / read2[4]:.1f}x FAISS's faster; one thread's read: at most "
                      f"{f128 / read[4]:.1f}x FAISS d=128")
            for r in rows:
                if r[0] == n and r[2].startswith("Kamae features kernel="):
                    print(f"    {r[2][len('Kamae features '):]}: {r[4]:,.1f} us "
                          f"({f128 / r[4]:.1f}x FAISS d=128)")


if __name__ == "__main__":
    main()
