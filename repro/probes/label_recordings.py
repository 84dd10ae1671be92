"""Which demo recording each committed row's model learnt from, written into the rows.

    python repro/probes/label_recordings.py [--preset cpu]

The committed cpu rows were swept before a row named its model's recording (`recording`, empty).
results/checks/model_recordings.json reconstructed it from the run's event log: each model's
training against the recordings of its demos the run made as it moved between machines, and
their digests where the run took them. This fills `recording` in results/<preset>/*/episodes.csv
from it: `sha256:<16 hex>` (the same digest `srg.data.demos.recording_digest` takes) where the
recording was digested, and `undigested:<n>` (the run's n-th recording of those demos, which
no digest can be compared with) where it was not. Every other field is left as it is; the file
is rewritten whole, to a temporary file renamed into place.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys

from srg.files import atomic_open
from srg.layout import SOURCE_ROOT, Layout
from srg.store import EPISODE_FIELDS, read_rows

MODEL_RECORDINGS = SOURCE_ROOT / "results" / "checks" / "model_recordings.json"


def recording_labels(found: dict) -> dict[str, str]:
    """Model key ("<train_sim>/<task>/<variant>[/seed-N]") -> its recording's label."""
    labels = {}
    for model, where in found["models"].items():
        sim_task = "/".join(model.split("/")[:2])
        (rec,) = [r for r in found["recordings"][sim_task] if r["recording"] == where["recording"]]
        labels[model] = f"sha256:{rec['digest']['sha256'][:16]}" if rec["digest"] else f"undigested:{rec['recording']}"
    return labels


def model_of(row: dict) -> str:
    seed = int(row["train_seed"])
    return f"{row['train_sim']}/{row['task']}/{row['variant']}" + (f"/seed-{seed}" if seed else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="cpu")
    args = ap.parse_args()
    labels = recording_labels(json.loads(MODEL_RECORDINGS.read_text()))
    summary = {}
    for path in sorted(Layout(args.preset, SOURCE_ROOT).preset_results().glob("*/episodes.csv")):
        rows = read_rows(path)
        missing = sorted({model_of(r) for r in rows} - set(labels))
        if missing:
            sys.exit(f"{path}: no recording known for {', '.join(missing)}")
        for r in rows:
            r["recording"] = labels[model_of(r)]
        with atomic_open(path, newline="") as f:
            writer = csv.DictWriter(f, EPISODE_FIELDS)
            writer.writeheader()
            writer.writerows(rows)
        summary[str(path.relative_to(SOURCE_ROOT))] = {m: labels[m] for m in sorted({model_of(r) for r in rows})}
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
