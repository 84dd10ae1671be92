"""Which library that picks its floating-point code by CPU makes a demo recording machine-dependent?

    python repro/probes/demo_dispatch.py --root /tmp/v2root --preset cpu --checkout /tmp/v2 [--episodes 2]
        [--sets mujoco/pickbig,pybullet/pickcup] [--settings default,as_avx2]
        [--against-record 2026-12-18T23:09:15] [--out results/checks/demo_dispatch.json]

Demos recorded again on another machine, at the same commit, differ from the first recording
(`repro/probes/demo_digest.py`), while two recordings on one machine are the same. The expert and the
simulators are seeded, so what changes from one machine to the next is the code that numerical
libraries choose at run time from the CPU's instruction set: numpy's SIMD loops, OpenBLAS's
kernels (the expert's inverse kinematics solves small linear systems every control step), Mesa
llvmpipe's generated shaders (MuJoCo's EGL renderer), OpenCV's filters (the camera model).

This machine cannot run another CPU's code, but each library can be told here to take another
of its paths. Each setting below records each set's first `--episodes` episodes again with the
run's checkout and one library moved off its default path, and compares them with the root's
recording array by array: which arrays differ, in how many episodes, from which step, and by how
much. The "default" setting is the control: it must find every set the same, or no other
result means anything. A library whose setting changes a set can make that set differ between
machines whose CPUs send it down different paths; one whose setting changes nothing here is not
shown to matter (its other paths, AVX-512 ones for example, are not reachable on this CPU).

On an AVX-512 CPU the other way round works too: `--against-record RECORDED_AT` also compares
each episode recorded again with the episode digest that an AVX2 machine's record in
results/checks/demo_digests.json gives it, so a setting that takes an AVX2 CPU's paths here
("openblas_haswell", "as_avx2") says whether those paths alone make the other machine's
recording (all its episodes the same) or not.

A checkout whose srg pins numpy's BLAS kernels (srg/blas.py) takes Haswell's by default on any
CPU that runs them: there "default" is the pinned path, the OpenBLAS settings move off it, and
"cpu_own_blas" (the kernels left to the CPU) is what matches a recording of an older checkout
made on this machine.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from demo_digest import OUT as DIGESTS
from demo_digest import checkout_commit, cpu, demo_set_digest, record_again, recorded_sets
from srg.data.demos import read_manifest
from srg.files import write_json_atomic
from srg.layout import SOURCE_ROOT, Layout
from srg.provenance import machine, provenance

OUT = SOURCE_ROOT / "results" / "checks" / "demo_dispatch.json"

# name: (environment added to the recording process, what it moves)
SETTINGS: dict[str, tuple[dict[str, str], str]] = {
    "default": ({}, "nothing: the control"),
    "numpy_baseline": ({"NPY_DISABLE_CPU_FEATURES": "X86_V3"},
                       "numpy's loops from AVX2/FMA3 to its SSE4.2 baseline"),
    "openblas_sandybridge": ({"OPENBLAS_CORETYPE": "Sandybridge"},
                             "OpenBLAS's kernels from Haswell's (FMA) to Sandybridge's (AVX, no FMA)"),
    "openblas_nehalem": ({"OPENBLAS_CORETYPE": "Nehalem"}, "OpenBLAS's kernels to Nehalem's (SSE only)"),
    "llvmpipe_sse41": ({"GALLIUM_OVERRIDE_CPU_CAPS": "sse4.1"}, "llvmpipe's generated shaders from AVX2/FMA to SSE4.1"),
    "softpipe": ({"GALLIUM_DRIVER": "softpipe"},
                 "Mesa's rasteriser from llvmpipe to softpipe: shows the renderer is reached"),
    "opencv_baseline": ({"OPENCV_CPU_DISABLE": "AVX,AVX2,FMA3,FP16,POPCNT,SSE4.1,SSE4.2"},
                        "OpenCV's dispatched filters from AVX2 to its SSE3 baseline"),
    # On an AVX-512 CPU: the paths an AVX2 CPU takes, to compare with an AVX2 machine's record.
    "openblas_haswell": ({"OPENBLAS_CORETYPE": "Haswell"},
                         "OpenBLAS's kernels from SkylakeX's (AVX-512) to Haswell's, an AVX2 CPU's"),
    "as_avx2": ({"OPENBLAS_CORETYPE": "Haswell", "NPY_DISABLE_CPU_FEATURES": "X86_V4,AVX512_ICL"},
                "OpenBLAS's kernels to Haswell's and numpy's loops from AVX-512 to AVX2, as an AVX2 CPU takes them"),
    # With a checkout that pins the kernels (srg/blas.py): the CPU's own, as an older checkout took them.
    "cpu_own_blas": ({"OPENBLAS_CORETYPE": ""}, "OpenBLAS's kernels left to the CPU, off srg's pin"),
}


def against_record(again: Path, recorded: dict) -> str:
    """How many of `again`'s episodes have the episode digest that an earlier demo-digest record
    of the same set gives the episode in the same place (a recording made on another machine)."""
    mine = demo_set_digest(again)["episode_sha256"]
    theirs = recorded["episode_sha256"][:len(mine)]
    return f"{sum(a == b for a, b in zip(mine, theirs))} of {len(mine)} episodes the same"


def array_differences(demos: Path, again: Path) -> dict[str, dict]:
    """Per array that differs between `again`'s episodes and the same episodes of `demos`: how
    many episodes differ, the first step that differs in any of them, how many of the values
    compared (over every episode) differ, and the largest absolute difference (NaNs in the same
    places count as equal)."""
    out: dict[str, dict] = {}
    values: dict[str, int] = {}
    for row in read_manifest(again):
        with np.load(demos / row["file"]) as first, np.load(again / row["file"]) as second:
            for name in sorted({*first.files, *second.files}):
                a, b = first[name], second[name]
                values[name] = values.get(name, 0) + int(a.size)
                if a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                    continue
                entry = out.setdefault(name, {"episodes": 0, "first_step": None, "max_abs": None,
                                              "values_differing": None})
                entry["episodes"] += 1
                if a.shape != b.shape:
                    entry.setdefault("shapes", []).append([list(a.shape), list(b.shape)])
                elif a.dtype.kind in "fiu" and a.ndim:
                    diff = np.abs(np.nan_to_num(a.astype(np.float64)) - np.nan_to_num(b.astype(np.float64)))
                    step = int(np.argmax(diff.reshape(len(diff), -1).max(axis=1) > 0))
                    entry["first_step"] = step if entry["first_step"] is None else min(entry["first_step"], step)
                    entry["max_abs"] = max(entry["max_abs"] or 0.0, float(diff.max()))
                    entry["values_differing"] = (entry["values_differing"] or 0) + int((diff > 0).sum())
    for name, entry in out.items():
        entry["values"] = values[name]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="the run root whose demos are compared against")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--checkout", type=Path, required=True, help="the checkout that recorded them (the run's commit)")
    ap.add_argument("--episodes", type=int, default=2, help="episodes of each set to record again per setting")
    ap.add_argument("--sets", default="", help="comma-separated sim/task sets (default: every set under the root)")
    ap.add_argument("--settings", default=",".join(SETTINGS), help=f"comma-separated, of {', '.join(SETTINGS)}")
    ap.add_argument("--against-record", default="", metavar="RECORDED_AT",
                    help="also compare each episode recorded again with this record of results/checks/demo_digests.json "
                         "(its recorded_at), made on another machine")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error(f"--episodes must be 1 or more, got {args.episodes}")
    settings = args.settings.split(",")
    if unknown := [s for s in settings if s not in SETTINGS]:
        ap.error(f"unknown setting(s) {unknown}: choose from {', '.join(SETTINGS)}")
    layout = Layout(args.preset, args.root.resolve())
    sets = [(sim, task, demos) for sim, task, demos in recorded_sets(layout)
            if not args.sets or f"{sim}/{task}" in args.sets.split(",")]
    if not sets:
        ap.error(f"no demo set {args.sets or ''} of preset {args.preset} under {args.root}")
    record = None
    if args.against_record:
        records = json.loads(DIGESTS.read_text())["records"] if DIGESTS.is_file() else []
        record = next((r for r in records if r["recorded_at"] == args.against_record), None)
        if record is None or not all("episode_sha256" in record["sets"].get(f"{sim}/{task}", {}) for sim, task, _ in sets):
            ap.error(f"no record at {args.against_record} in {DIGESTS} with the episode digests of every set")
    checkout = args.checkout.resolve()
    results: dict[str, dict] = {}
    versus_record: dict[str, dict] = {}
    for name in settings:
        env, _ = SETTINGS[name]
        for sim, task, demos in sets:
            start = time.perf_counter()
            with tempfile.TemporaryDirectory(prefix="demo_dispatch_") as scratch:
                again = record_again(checkout, sim, task, args.preset, args.episodes, Path(scratch), env)
                differ = array_differences(demos, again)
                if record is not None:
                    versus_record.setdefault(name, {})[f"{sim}/{task}"] = against_record(again, record["sets"][f"{sim}/{task}"])
            results.setdefault(name, {})[f"{sim}/{task}"] = differ or "same"
            summary = ", ".join(f"{k} ({v['episodes']} ep, from step {v['first_step']}, max {v['max_abs']:.3g}, "
                                f"{v['values_differing'] / v['values']:.3%} of values)"
                                if v["max_abs"] is not None else f"{k} ({v['episodes']} ep)"
                                for k, v in differ.items()) or "same"
            if record is not None:
                summary += f"; against {args.against_record}: {versus_record[name][f'{sim}/{task}']}"
            print(f"{name:22s} {sim + '/' + task:18s} {time.perf_counter() - start:5.1f} s  {summary}", flush=True)
    controls = results.get("default", {})
    write_json_atomic(args.out, {
        "what": __doc__.splitlines()[0], "command": "python repro/probes/demo_dispatch.py " + " ".join(
            f"--{k} {v}" for k, v in (("root", args.root), ("preset", args.preset), ("checkout", args.checkout),
                                      ("episodes", args.episodes), ("sets", args.sets), ("settings", args.settings),
                                      ("against-record", args.against_record))
            if v != ""),
        "machine": machine(), "cpu": cpu(), "recorded_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "provenance": provenance(), "checkout_commit": checkout_commit(checkout), "episodes": args.episodes,
        "settings": {name: {"env": SETTINGS[name][0], "moves": SETTINGS[name][1]} for name in settings},
        "control_same": all(v == "same" for v in controls.values()) if controls else None,
        "results": results,
        **({"against_record": {"recorded_at": args.against_record, "machine": record["machine"], "cpu": record.get("cpu"),
                               "results": versus_record}} if record is not None else {})})


if __name__ == "__main__":
    main()
