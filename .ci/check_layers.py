#!/usr/bin/env python3
"""Fails if a library module imports one above it (the layers of src/lib.rs and
docs/architecture.md), i.e. if the module graph has a cycle or a layer is crossed upwards."""
import pathlib
import re
import sys

# Bottom to top; modules on one line are one layer and may not import each other in a cycle.
LAYERS = [
    ["error", "stats", "linalg", "simd"],
    ["io"],
    ["pairs"],
    ["ingest"],
    ["features"],
    ["model"],
    ["intensity"],
    ["histogram"],
    ["sample"],
    ["control"],
    ["synth"],
    ["report"],
    ["scan"],
    ["study"],
    ["fuzzing"],
]
rank = {m: i for i, layer in enumerate(LAYERS) for m in layer}
src = pathlib.Path(__file__).resolve().parent.parent / "src"
bad = []
for f in sorted(src.rglob("*.rs")):
    rel = f.relative_to(src)
    top = rel.parts[0].removesuffix(".rs")
    if top in ("lib", "main", "cli"):
        continue
    if top not in rank:
        bad.append(f"{rel}: module `{top}` is in no layer of .ci/check_layers.py")
        continue
    text = re.sub(r"//[^\n]*", "", f.read_text())
    for m in sorted(set(re.findall(r"\bcrate::([a-z_]+)", text))):
        if m in ("Error", "Result") or m == top:
            continue
        if m not in rank:
            continue
        if rank[m] >= rank[top] and m != top:
            bad.append(f"{rel}: `{top}` imports `crate::{m}`, which is not below it")
if bad:
    print("layer check FAILED:\n  " + "\n  ".join(bad))
    sys.exit(1)
print(f"layers: no module imports one above it ({sum(1 for _ in src.rglob('*.rs'))} files)")
