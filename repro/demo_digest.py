"""Are demos recorded again on a new machine the same as before? A digest of their contents.

    python repro/demo_digest.py --root /tmp/v2root --preset cpu   # record this machine's, compare

A run that outlives its machine records its demos again (they are not carried: hundreds of MB),
so the models trained after the move learn from a second recording at the same commit. The
expert and the simulators are seeded, so the two should be the same array for array; this
checks it. Each demo set's digest is the sha256 of its episodes' arrays (in the manifest's
order: every array's name, dtype, shape and bytes), so the zip files' own timestamps and
compression do not count. The digests are appended to results/checks/demo_digests.json, one
record per call (its machine and boot named), and each set is compared with every earlier
record of it at the same commit: "same", "differs" or "new".
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from srg.data.demos import read_manifest
from srg.files import write_json_atomic
from srg.layout import SOURCE_ROOT, Layout
from srg.provenance import machine, provenance

OUT = SOURCE_ROOT / "results" / "checks" / "demo_digests.json"


def demo_set_digest(demos: Path) -> dict:
    """The sha256 of a demo set's arrays, episode by episode in the manifest's order."""
    sha = hashlib.sha256()
    rows = read_manifest(demos)
    for row in rows:
        with np.load(demos / row["file"], allow_pickle=False) as episode:
            for name in sorted(episode.files):
                array = np.ascontiguousarray(episode[name])
                sha.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
                sha.update(array.tobytes())
    return {"episodes": len(rows), "sha256": sha.hexdigest()}


def record(layout: Layout) -> dict:
    """This machine's digest of every demo set under the root, with the commit that recorded it."""
    sets = {}
    for recorded in sorted(layout.root.glob(f"data/{layout.preset}/*/*/demos/provenance.json")):
        demos = recorded.parent
        sim, task = demos.parent.parent.name, demos.parent.name
        sets[f"{sim}/{task}"] = {"git_commit": json.loads(recorded.read_text())["git_commit"],
                                 **demo_set_digest(demos)}
    if not sets:
        raise SystemExit(f"demo_digest: no demo set of preset {layout.preset} under {layout.root}")
    return {"machine": machine(), "recorded_at": time.strftime("%Y-%m-%dT%H:%M:%S"), "root": str(layout.root),
            "command": "python repro/demo_digest.py " + " ".join(sys.argv[1:]), "provenance": provenance(),
            "sets": sets}


def compare(new: dict, earlier: list[dict]) -> dict[str, str]:
    """Each set of `new` against the earlier records of the same set and commit."""
    out = {}
    for name, s in new["sets"].items():
        before = [r["sets"][name]["sha256"] for r in earlier
                  if name in r["sets"] and r["sets"][name]["git_commit"] == s["git_commit"]]
        out[name] = "new" if not before else "same" if all(b == s["sha256"] for b in before) else "differs"
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="the run root (SRG_ROOT of the run)")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    new = record(Layout(args.preset, args.root.resolve()))
    earlier = json.loads(args.out.read_text())["records"] if args.out.exists() else []
    new["against_earlier_records"] = compare(new, earlier)
    write_json_atomic(args.out, {"what": __doc__.splitlines()[0], "records": [*earlier, new]})
    print(json.dumps(new["against_earlier_records"]))


if __name__ == "__main__":
    main()
