"""Do two roots hold the same demos and the same episode rows? The check that a change which
must not alter what the harness records (a refactor) alters nothing.

    python repro/same_outputs.py --a ROOT_A --b ROOT_B --preset smoke

Compares every demo episode under data/<preset>/ of both roots array by array (exact equality,
dtype and shape included), every episodes.csv row under results/<preset>/ field by field,
except the fields that describe the run rather than the episode (`wall_seconds`, `git_commit`),
and every trained model under runs/<preset>/ (policy checkpoints with their EMA weights,
optimiser and RNG state; the perception models) tensor by tensor. Prints one JSON object; exits
1 if anything differs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from srg.store import read_rows

RUN_FIELDS = ("wall_seconds", "git_commit")


def compare_demos(a: Path, b: Path) -> dict:
    files = sorted(p.relative_to(a) for p in a.rglob("episode_*.npz"))
    other = sorted(p.relative_to(b) for p in b.rglob("episode_*.npz"))
    differences = [f"only in one root: {p}" for p in sorted(set(files) ^ set(other))]
    arrays = 0
    for rel in sorted(set(files) & set(other)):
        with np.load(a / rel, allow_pickle=False) as x, np.load(b / rel, allow_pickle=False) as y:
            if sorted(x.files) != sorted(y.files):
                differences.append(f"{rel}: fields {sorted(x.files)} vs {sorted(y.files)}")
                continue
            for k in x.files:
                arrays += 1
                u, v = x[k], y[k]
                # NaN marks what a frame lacks (a grasp box of an object out of view): equal to itself
                nan_equal = u.dtype.kind in "fc"
                if u.dtype != v.dtype or u.shape != v.shape or not np.array_equal(u, v, equal_nan=nan_equal):
                    differences.append(f"{rel}: {k} differs")
    return {"episodes": len(set(files) & set(other)), "arrays": arrays, "differences": differences}


def _key(r: dict) -> tuple:
    return tuple(r[k] for k in ("task", "sim", "train_sim", "variant", "preset", "exposure_ms", "trial"))


def compare_rows(a: Path, b: Path) -> dict:
    differences, n = [], 0
    files = sorted(p.relative_to(a) for p in a.rglob("episodes.csv"))
    for rel in files:
        ra = {_key(r): r for r in read_rows(a / rel)}
        rb = {_key(r): r for r in read_rows(b / rel)} if (b / rel).exists() else {}
        differences += [f"{rel}: cell {k} in one root only" for k in sorted(set(ra) ^ set(rb))]
        for k in sorted(set(ra) & set(rb)):
            n += 1
            diff = [f for f in ra[k] if f not in RUN_FIELDS and ra[k][f] != rb[k][f]]
            if diff:
                differences.append(f"{rel}: cell {k}: {', '.join(f'{f} {ra[k][f]!r} vs {rb[k][f]!r}' for f in diff)}")
    return {"files": [str(f) for f in files], "rows": n, "differences": differences}


def _same(x, y) -> bool:
    """Exact equality of two loaded checkpoints' values: tensors (dtype, shape and every
    element), arrays, and containers of them."""
    import torch

    if isinstance(x, torch.Tensor) or isinstance(y, torch.Tensor):
        return (isinstance(x, torch.Tensor) and isinstance(y, torch.Tensor) and x.dtype == y.dtype
                and x.shape == y.shape and torch.equal(x, y))
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        return x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind in "fc")
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_same(u, v) for u, v in zip(x, y))
    return x == y


def compare_models(a: Path, b: Path) -> dict:
    """Every `*.pt` under runs/<preset>/ of both roots, loaded and compared value by value."""
    import torch

    files = sorted(p.relative_to(a) for p in a.rglob("*.pt"))
    other = sorted(p.relative_to(b) for p in b.rglob("*.pt")) if b.exists() else []
    differences = [f"only in one root: {p}" for p in sorted(set(files) ^ set(other))]
    for rel in sorted(set(files) & set(other)):
        x = torch.load(a / rel, map_location="cpu", weights_only=False)
        y = torch.load(b / rel, map_location="cpu", weights_only=False)
        keys = sorted(set(x) | set(y)) if isinstance(x, dict) and isinstance(y, dict) else [None]
        for k in keys:
            if not _same(x.get(k) if k is not None else x, y.get(k) if k is not None else y):
                differences.append(f"{rel}: {k} differs")
    return {"models": len(set(files) & set(other)), "differences": differences}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", type=Path, required=True)
    ap.add_argument("--b", type=Path, required=True)
    ap.add_argument("--preset", default="smoke")
    args = ap.parse_args()
    out = {"demos": compare_demos(args.a / "data" / args.preset, args.b / "data" / args.preset),
           "rows": compare_rows(args.a / "results" / args.preset, args.b / "results" / args.preset),
           "models": compare_models(args.a / "runs" / args.preset, args.b / "runs" / args.preset)}
    out["same"] = not (out["demos"]["differences"] or out["rows"]["differences"] or out["models"]["differences"])
    print(json.dumps(out, indent=1))
    sys.exit(0 if out["same"] else 1)


if __name__ == "__main__":
    main()
