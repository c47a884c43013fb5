"""cf-scan from Python: the library's stages on Arrow tables.

    import cf_scan
    t = cf_scan.read_pairs("highD/data")                    # pyarrow.Table, frame schema
    m = cf_scan.Model.load("model.json")                     # or cf_scan.Model.fit(t)
    s = m.score(t)                                           # pyarrow.Table: pair_id, frame, t_s, js, w2

Tables go in and out through the Arrow C stream interface (no copies through Python objects):
any object with ``__arrow_c_stream__`` is accepted where a table is (pyarrow, polars, DuckDB).
Sharded scans: :func:`scan_shard` and :func:`merge` (as ``cf-scan scan --shard`` and
``cf-scan merge``); the Ray Data pipeline is :mod:`cf_scan.ray`. Errors are
:class:`CfScanError` with the message the CLI prints (naming the file and what is wrong).
Units: ``schemas/`` of the repository (js in nats, w2 in m/s², times in s, lengths in m).
"""

from __future__ import annotations

import json
import os
from typing import Iterable, Sequence, Union

import pyarrow as pa

from ._cf_scan import CfScanError, Model, __version__
from . import _cf_scan

PathLike = Union[str, "os.PathLike[str]"]

__all__ = [
    "CfScanError",
    "Model",
    "__version__",
    "merge",
    "merge_histograms",
    "read_pairs",
    "resolve",
    "scan_shard",
]


def _paths(paths: Union[PathLike, Iterable[PathLike]]) -> list:
    if isinstance(paths, (str, bytes, os.PathLike)):
        return [os.fspath(paths)]
    out = [os.fspath(p) for p in paths]
    if not out:
        raise CfScanError("no input paths")
    return out


def resolve(paths: Union[PathLike, Iterable[PathLike]]) -> list:
    """The inputs a scan of ``paths`` reads, in its order (input ``i`` is shard ``i mod N``'s)."""
    return _cf_scan.resolve(_paths(paths))


def read_pairs(
    paths: Union[PathLike, Iterable[PathLike]],
    *,
    rate_hz: float = 5.0,
    min_duration_s: float = 20.0,
    rules: str = "corrected",
) -> pa.Table:
    """Reads inputs (highD, pair tables, frame tables, fleet logs) into a frame table, as
    ``cf-scan pairs`` does."""
    return _cf_scan.read_pairs(_paths(paths), rate_hz, min_duration_s, rules)


def scan_shard(
    inputs: Union[PathLike, Iterable[PathLike]],
    index: int,
    count: int,
    model: PathLike,
    out: PathLike,
    *,
    fractions: Sequence[float] = (3.0, 10.0, 30.0),
    per: str = "pair",
    by: str = "js",
    seed: int = 0,
    bins: int = 100,
    hist_scale: str = "linear",
    review: Union[int, str] = 20,
    force: bool = False,
    rate_hz: float = 5.0,
    min_duration_s: float = 20.0,
    rules: str = "corrected",
) -> dict:
    """Shard ``index`` of ``count`` of a scan (``cf-scan scan --shard index/count``): writes
    its partial directory to ``out`` and returns what it did."""
    return _cf_scan.scan_shard(
        _paths(inputs), index, count, os.fspath(model), os.fspath(out), [float(f) for f in fractions],
        per, by, seed, bins, hist_scale, str(review), force, rate_hz, min_duration_s, rules,
    )


def merge(parts: Iterable[PathLike], out: PathLike, *, force: bool = False) -> dict:
    """Merges every shard's partial into ``out`` (``cf-scan merge``); returns the summary."""
    return json.loads(_cf_scan.merge(_paths(parts), os.fspath(out), force))


def merge_histograms(parts: Iterable[PathLike]) -> pa.Table:
    """The histogram counts of partial directories added up, as the long-form table of
    ``histograms.csv``."""
    return _cf_scan.merge_histogram_parts(_paths(parts))
