"""A cf-scan scan as a Ray Data pipeline.

    python -m cf_scan.ray scan <paths...> --model model.json --out DIR [--workers N]

or ``cf_scan.ray.scan(paths, "model.json", "DIR")``: a Ray Dataset with one row per input of
the run (the inputs as ``cf-scan scan`` resolves them), cf-scan's readers and scorer in
``map_batches`` tasks (each input one shard of the run: its pairs read, scored and summarised
into a partial directory), and the partials merged on the driver into exactly the outputs of
``cf-scan scan <paths...> --model model.json --out DIR`` with the same settings
(``docs/sharding.md``). Connects to a running Ray cluster when there is one (``address``,
``RAY_ADDRESS``), otherwise starts a local one. Every worker must see the inputs, the model and
the work directory at the same paths (a shared file system on a multi-node cluster).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from typing import Iterable, Optional, Sequence, Union

import cf_scan

__all__ = ["scan", "main"]


class _ScoreInputs:
    """The map_batches task: every input of the batch as one shard of the run."""

    def __init__(self, paths, count, model, work, cwd, settings):
        self.paths, self.count, self.model, self.work = paths, count, model, work
        self.settings = settings
        # Relative input paths are the driver's: read them from its directory, so that the
        # frame table's `source` column is what a single scan writes.
        if cwd and os.path.isdir(cwd):
            os.chdir(cwd)

    def __call__(self, batch):
        import numpy as np

        dirs = []
        for i in batch["index"]:
            i = int(i)
            r = cf_scan.scan_shard(
                self.paths, i, self.count, self.model, os.path.join(self.work, str(i)),
                force=True, **self.settings,
            )
            dirs.append(r["dir"])
        return {"part": np.array(dirs, dtype=object)}


def scan(
    paths: Union[str, Iterable[str]],
    model: str,
    out: str,
    *,
    workers: Optional[int] = None,
    threads_per_worker: Optional[int] = None,
    fractions: Sequence[float] = (3.0, 10.0, 30.0),
    per: str = "pair",
    by: str = "js",
    seed: int = 0,
    bins: int = 100,
    hist_scale: str = "linear",
    review: Union[int, str] = 20,
    force: bool = False,
    work_dir: Optional[str] = None,
    address: Optional[str] = None,
) -> dict:
    """Scans ``paths`` under ``model`` into ``out`` on Ray; returns the summary (``summary.json``)
    with the run's wall time under ``ray``."""
    import ray

    paths = cf_scan._paths(paths)
    inputs = cf_scan.resolve(paths)
    if not inputs:
        raise cf_scan.CfScanError("no inputs in " + ", ".join(paths))
    if os.path.exists(out) and os.listdir(out) and not force:
        raise cf_scan.CfScanError(f"{out}: directory is not empty (force=True replaces cf-scan's outputs)")
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    workers = workers or cpus
    threads = threads_per_worker or max(1, cpus // workers)
    parent = os.path.dirname(os.path.abspath(out))
    os.makedirs(parent, exist_ok=True)
    work = work_dir or tempfile.mkdtemp(prefix=".cf-scan-ray-", dir=parent)
    settings = dict(fractions=[float(f) for f in fractions], per=per, by=by, seed=seed, bins=bins,
                    hist_scale=hist_scale, review=str(review))
    t0 = time.perf_counter()
    try:
        ds = ray.data.from_items([{"index": i} for i in range(len(inputs))],
                                 override_num_blocks=len(inputs))
        parts = ds.map_batches(
            _ScoreInputs,
            # The model path as given (read from the driver's directory): the summary names it
            # as a single scan does.
            fn_constructor_args=(paths, len(inputs), os.fspath(model), os.path.abspath(work),
                                 os.getcwd(), settings),
            batch_size=1,
            compute=ray.data.ActorPoolStrategy(size=workers),
            num_cpus=threads,
            runtime_env={"env_vars": {"RAYON_NUM_THREADS": str(threads)}},
        ).take_all()
        summary = cf_scan.merge([p["part"] for p in parts], out, force=force)
    finally:
        if work_dir is None:
            shutil.rmtree(work, ignore_errors=True)
    summary["ray"] = {"workers": workers, "threads_per_worker": threads,
                      "wall_seconds": time.perf_counter() - t0}
    return summary


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m cf_scan.ray", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("scan", help="scan inputs on Ray into the outputs of cf-scan scan")
    s.add_argument("paths", nargs="+")
    s.add_argument("--model", required=True, help="model file from cf-scan fit")
    s.add_argument("--out", default="cf-scan-out")
    s.add_argument("--workers", type=int, default=None, help="concurrent tasks (default: the cluster's CPUs)")
    s.add_argument("--threads-per-worker", type=int, default=None)
    s.add_argument("--fractions", default="3,10,30", help="subset sizes, percent")
    s.add_argument("--per", choices=["pair", "population"], default="pair")
    s.add_argument("--by", choices=["js", "w2"], default="js")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--bins", type=int, default=100)
    s.add_argument("--hist-scale", choices=["linear", "log"], default="linear")
    s.add_argument("--review", default="20")
    s.add_argument("--force", action="store_true")
    s.add_argument("--address", default=None, help="Ray cluster address (default: RAY_ADDRESS or a local cluster)")
    a = p.parse_args(argv)
    try:
        summary = scan(
            a.paths, a.model, a.out, workers=a.workers, threads_per_worker=a.threads_per_worker,
            fractions=[float(f) for f in a.fractions.split(",")], per=a.per, by=a.by, seed=a.seed,
            bins=a.bins, hist_scale=a.hist_scale, review=a.review, force=a.force, address=a.address,
        )
    except cf_scan.CfScanError as e:
        print(f"cf-scan: error: {e}", file=sys.stderr)
        return 1
    r = summary["ray"]
    print(f"scanned {len(summary.get('inputs', []))} input argument(s) on Ray: {r['workers']} workers x "
          f"{r['threads_per_worker']} threads, {r['wall_seconds']:.1f} s -> {a.out}")
    failed = summary.get("failed_inputs") or []
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
