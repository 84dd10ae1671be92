"""Are demos recorded again on a new machine the same as before? A digest of their contents.

    python repro/probes/demo_digest.py --root /tmp/v2root --preset cpu   # record this machine's, compare
    python repro/probes/demo_digest.py --root /tmp/v2root --preset cpu --repeat 3 --checkout /tmp/v2
        # and record each set's first 3 episodes again here, with the run's checkout, to compare

A run that outlives its machine records its demos again (they are not carried: hundreds of MB),
so the models trained after the move learn from a second recording at the same commit. The
expert and the simulators are seeded, so the two should be the same array for array; this
checks it. Each demo set's digest is the sha256 of its episodes' arrays (in the manifest's
order: every array's name, dtype, shape and bytes), so the zip files' own timestamps and
compression do not count. Each array's own digest over the set and each episode's digest are
kept too, so a set that differs says where: in the images alone (the renderer), or in the
states and actions (the physics or the expert), and in how many episodes. The digests are
appended to results/checks/demo_digests.json, one record per call (its machine, boot and CPU
named), and each set is compared with each earlier record of it at the same commit, by that
record's time: "same" or "differs" (with where, when the earlier record has the digests to
tell); a set that no earlier record has is "new". `--repeat N`
records the first N episodes of every set again on this machine, in a scratch folder, with the
checkout `--checkout` (the run's commit), and compares them array by array with the root's: two
recordings on one machine that differ would make a difference between machines meaningless.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


from srg.blas import environment_for_other_code
from srg.data.demos import MANIFEST, episode_arrays, read_manifest
from srg.files import write_json_atomic
from srg.layout import SOURCE_ROOT, Layout
from srg.provenance import machine, provenance

OUT = SOURCE_ROOT / "results" / "checks" / "demo_digests.json"


def demo_set_digest(demos: Path) -> dict:
    """The sha256 of a demo set's arrays, episode by episode in the manifest's order, with each
    array's digest over the set, each episode's digest (its first 16 hex digits) and its steps
    (which a model's records of its training frames can be checked against)."""
    whole, arrays, episodes = hashlib.sha256(), {}, []
    rows = read_manifest(demos)
    for row in rows:
        episode = hashlib.sha256()
        for name, head, data in episode_arrays(demos / row["file"]):
            for sha in (whole, episode, arrays.setdefault(name, hashlib.sha256())):
                sha.update(head)
                sha.update(data)
        episodes.append(episode.hexdigest()[:16])
    return {"episodes": len(rows), "sha256": whole.hexdigest(),
            "arrays": {name: sha.hexdigest() for name, sha in arrays.items()}, "episode_sha256": episodes,
            "episode_steps": [int(row["steps"]) for row in rows]}


def cpu() -> dict:
    """The CPU the digests were taken on: its model and its instruction-set flags (a digest of
    them all, and the vector extensions by name), which decide the floating-point paths that
    numerical libraries pick at run time."""
    info = Path("/proc/cpuinfo")
    fields = dict(line.split(":", 1) for line in info.read_text().splitlines() if ":" in line) if info.exists() else {}
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    flags = fields.get("flags", "").split()
    return {"model": fields.get("model name"), "flags_sha256": hashlib.sha256(" ".join(sorted(flags)).encode())
            .hexdigest()[:16], "vector": sorted(f for f in flags if f.startswith(("avx", "sse", "fma", "f16c", "amx")))}


def where_they_differ(a: dict, b: dict) -> str:
    """Which arrays and how many episodes differ between two digests of one set, where both
    have the per-array and per-episode digests."""
    if "arrays" not in a or "arrays" not in b:
        return ""
    arrays = sorted(n for n in {*a["arrays"], *b["arrays"]} if a["arrays"].get(n) != b["arrays"].get(n))
    pairs = list(zip(a["episode_sha256"], b["episode_sha256"]))
    changed = sum(x != y for x, y in pairs) + abs(len(a["episode_sha256"]) - len(b["episode_sha256"]))
    return f" (arrays: {', '.join(arrays)}; episodes: {changed} of {max(len(a['episode_sha256']), len(b['episode_sha256']))})"


def record(layout: Layout) -> dict:
    """This machine's digest of every demo set under the root, with the commit that recorded it."""
    sets = {}
    for sim, task, demos in recorded_sets(layout):
        sets[f"{sim}/{task}"] = {"git_commit": json.loads((demos / "provenance.json").read_text())["git_commit"],
                                 **demo_set_digest(demos)}
    if not sets:
        raise SystemExit(f"demo_digest: no demo set of preset {layout.preset} under {layout.root}")
    return {"machine": machine(), "cpu": cpu(), "recorded_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "root": str(layout.root), "command": "python repro/probes/demo_digest.py " + " ".join(sys.argv[1:]),
            "provenance": provenance(), "sets": sets}


def checkout_commit(checkout: Path) -> str:
    """The commit a checkout is at: the code that records the episodes again."""
    return subprocess.run(["git", "-C", str(checkout), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()


def record_again(checkout: Path, sim: str, task: str, preset: str, episodes: int, scratch: Path,
                 env: dict[str, str] | None = None) -> Path:
    """The set's first `episodes` recorded again by `srg demos` run in `checkout`, under a scratch
    root, with the preset's settings and `env` added to this process's environment (less the BLAS
    kernels srg pinned here: the checkout's code chooses those as it does in a run)."""
    again = scratch / "demos"
    subprocess.run([sys.executable, "-m", "srg", "demos", "--task", task, "--sim", sim, "--preset", preset,
                    "--root", str(scratch), "--out", str(again), "--episodes", str(episodes)],
                   cwd=checkout, check=True, capture_output=True,
                   env={**environment_for_other_code(), "SRG_ROOT": str(scratch),
                        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **(env or {})})
    return again


def recorded_sets(layout: Layout) -> list[tuple[str, str, Path]]:
    """(sim, task, demo folder) of every demo set recorded under the root on this machine: one with
    its manifest. A restored root holds the provenance of sets recorded on earlier machines
    (`repro/carry_run.py`), not their episodes."""
    return [(p.parent.parent.parent.name, p.parent.parent.name, p.parent)
            for p in sorted(layout.root.glob(f"data/{layout.preset}/*/*/demos/provenance.json"))
            if (p.parent / MANIFEST).exists()]


def repeat(layout: Layout, episodes: int, checkout: Path) -> dict:
    """Each set's first `episodes` recorded again on this machine by `srg demos` run in
    `checkout`, with the preset's settings, and compared with the root's episodes array by array."""
    out = {"checkout_commit": checkout_commit(checkout), "episodes": episodes, "sets": {}}
    for sim, task, demos in recorded_sets(layout):
        with tempfile.TemporaryDirectory(prefix="demo_repeat_") as scratch:
            again = record_again(checkout, sim, task, layout.preset, episodes, Path(scratch))
            out["sets"][f"{sim}/{task}"] = compare_episodes(demos, again)
    return out


def compare_episodes(demos: Path, again: Path) -> str:
    """"same", or the arrays that differ between the episodes of `again` and those of `demos`."""
    differ = set()
    rows = read_manifest(again)
    for row in rows:
        mine = {name: (head, data) for name, head, data in episode_arrays(demos / row["file"])}
        theirs = {name: (head, data) for name, head, data in episode_arrays(again / row["file"])}
        differ |= {n for n in {*mine, *theirs} if mine.get(n) != theirs.get(n)}
    return "same" if not differ else f"differs (arrays: {', '.join(sorted(differ))}; {len(rows)} episodes)"


def compare(new: dict, earlier: list[dict]) -> dict[str, str | dict[str, str]]:
    """Each set of `new` against each earlier record of the same set and commit, by the record's
    time: "same", or "differs" and where; "new" for a set that no earlier record has."""
    out: dict[str, str | dict[str, str]] = {}
    for name, s in new["sets"].items():
        verdicts = {r.get("recorded_at", f"record {i + 1}"):
                    "same" if r["sets"][name]["sha256"] == s["sha256"] else "differs" + where_they_differ(r["sets"][name], s)
                    for i, r in enumerate(earlier)
                    if name in r["sets"] and r["sets"][name]["git_commit"] == s["git_commit"]}
        out[name] = verdicts or "new"
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="the run root (SRG_ROOT of the run)")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--repeat", type=int, default=0, metavar="N",
                    help="record each set's first N episodes again here and compare them with the root's")
    ap.add_argument("--checkout", type=Path, default=SOURCE_ROOT,
                    help="with --repeat: the checkout that records them (the run's commit)")
    args = ap.parse_args()
    if args.repeat < 0:
        ap.error(f"--repeat must be 0 or more episodes, got {args.repeat}")
    layout = Layout(args.preset, args.root.resolve())
    new = record(layout)
    earlier = json.loads(args.out.read_text())["records"] if args.out.exists() else []
    new["against_earlier_records"] = compare(new, earlier)
    if args.repeat:
        new["repeated_on_this_machine"] = repeat(layout, args.repeat, args.checkout.resolve())
    write_json_atomic(args.out, {"what": __doc__.splitlines()[0], "records": [*earlier, new]})
    print(json.dumps({"against_earlier_records": new["against_earlier_records"],
                      **({"repeated_on_this_machine": new["repeated_on_this_machine"]["sets"]} if args.repeat else {})}))


if __name__ == "__main__":
    main()
