"""Speed of a sweep: the same runs with 1 and 2 workers (issue 15's benchmark, not a test).

    python -m drake_vic.perf.sweep_bench                      # 20 robustness runs, 1 then 2 workers
    python -m drake_vic.perf.sweep_bench --runs 4 --duration 1 # a smoke test

For each worker count, a ``LocalCluster`` of that many single-threaded worker processes is
started and warmed (pydrake imported: not counted), then the same first ``--runs`` runs of
the spec are swept into a temporary directory. Printed: the sweep's wall time (first
submission to last row written), the sum of the runs' own times (``task_time_s``: build,
simulate, summarize, on the worker), the wall-time ratio 1 -> 2 workers, and the per-run
overhead of the sweep with one worker, ``(wall - sum of run times) / runs`` (scheduling,
transfers, writing the table), as a fraction of the mean run time. With 2 workers the idle
tail (the last run alone on one worker) also counts against the ratio. Timings on a shared
machine are noisy: run it when nothing else runs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path


def bench(spec: str, runs: int, workers: int, duration: float | None) -> dict:
    import logging

    import dask
    from distributed import Client, LocalCluster

    from drake_vic.experiment.sweep import run_sweep, warm_worker
    from drake_vic.experiment.sweep_spec import load_sweep

    probe = load_sweep(spec, duration=duration)
    sweep = load_sweep(spec, samples=math.ceil(runs / probe.n_cells), duration=duration)
    t0 = time.perf_counter()
    with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        client.run(warm_worker)
        start_s = time.perf_counter() - t0
        with tempfile.TemporaryDirectory(prefix="drake_vic_sweep_bench_") as out:
            result = run_sweep(sweep, out, client=client, progress=None, report=False)
    finally:
        client.close()
        cluster.close()
    rows = [r for r in result.rows if r["status"] != "rejected"][:runs]
    task = sum(float(r["task_time_s"]) for r in rows)
    sim = sum(float(r["wall_time_s"] or 0.0) for r in rows)
    n = len(rows)
    return {"workers": workers, "runs": n, "cluster_start_s": start_s, "wall_s": result.wall_s,
            "sum_task_s": task, "sum_simulation_s": sim, "table_write_s": result.write_s,
            "overhead_per_run_s": (result.wall_s * workers - task) / n if n else math.nan,
            "mean_task_s": task / n if n else math.nan,
            "statuses": sorted({r["status"] for r in rows})}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drake_vic.perf.sweep_bench",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--spec", default="robustness", help="sweep spec (default robustness)")
    parser.add_argument("--runs", type=int, default=20, help="runs per sweep (default 20)")
    parser.add_argument("--duration", type=float, default=None,
                        help="cut every run to S seconds (default: the spec's)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                        help="worker counts to compare (default: 1 2)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    args = parser.parse_args(argv)
    results = []
    for w in args.workers:
        print(f"{args.runs} runs of {args.spec} with {w} worker(s) ...", file=sys.stderr)
        results.append(bench(args.spec, args.runs, w, args.duration))
    print("| workers | runs | wall [s] | sum of run times [s] | overhead per run [s] | "
          "overhead [% of a run] | table writes [s] |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in results:
        print(f"| {r['workers']} | {r['runs']} | {r['wall_s']:.1f} | {r['sum_task_s']:.1f} | "
              f"{r['overhead_per_run_s']:.3f} | "
              f"{100 * r['overhead_per_run_s'] / r['mean_task_s']:.2f} | "
              f"{r['table_write_s']:.2f} |")
    by = {r["workers"]: r for r in results}
    if 1 in by and 2 in by:
        ratio = by[1]["wall_s"] / by[2]["wall_s"]
        print(f"wall-time ratio 1 -> 2 workers: {ratio:.2f} (goal >= 1.8)")
    if 1 in by:
        r = by[1]
        print(f"per-run overhead, 1 worker: {r['overhead_per_run_s']:.3f} s = "
              f"{100 * r['overhead_per_run_s'] / r['mean_task_s']:.2f} % of the mean run "
              f"({r['mean_task_s']:.1f} s; goal < 2 %)")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
