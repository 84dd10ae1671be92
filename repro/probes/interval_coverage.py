"""How often Table 1's 95% intervals cover the truth, on synthetic sweeps with a known per-scene
effect (srg/synthetic.py), against the interval the report used before (Wilson on the pooled
episodes, as if the 200 episodes of an AVG were independent).

    python repro/probes/interval_coverage.py [--draws 1000]

Writes results/checks/interval_coverage.json: per design (metric, level, scene spread, seeds,
seed spread, or a paired difference), the coverage and mean width of srg.stats' interval, and
for TSR AVGs the naive interval's coverage; per design of one model's drop to the other
simulator (its training seeds evaluated in both), the coverage and width of the drop's interval
with its seeds paired against the one with the trials' correlation alone; and per design of the
cross-simulator contrast (how much more one model drops than another, each trained with several
seeds that may transfer unequally), the coverage of `paired_contrast` against a contrast blind
to the seeds (the trials' spread alone, as it was computed before). tests/test_stats.py asserts
the designs it covers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().parents[2]


def naive_tsr_coverage(design, draws: int, seed: int) -> float:
    from srg.stats import wilson
    from srg.synthetic import draw, true_value

    rng = np.random.default_rng(seed)
    truth, covered = true_value(design), 0
    for _ in range(draws):
        cells = [v for by_seed in draw(rng, design)[0].values() for v in by_seed.values()]
        lo, hi = wilson(sum(s for s, _ in cells), len(cells))
        covered += lo <= truth <= hi
    return covered / draws


def seed_blind_contrast(estimates, weights):
    """The contrast's interval from the trials' spread of the seed-averaged pseudo-values alone."""
    import math

    from scipy import stats

    value = float(sum(w * e.value for w, e in zip(weights, estimates)))
    common = sorted(set.intersection(*(set(e.trial_values) for e in estimates)))
    y = np.array([sum(w * e.trial_values[i] for w, e in zip(weights, estimates)) for i in common])
    half = float(stats.t.ppf(0.975, len(common) - 1)) * float(y.std(ddof=1)) / math.sqrt(len(common))
    return value, value - half, value + half


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--draws", type=int, default=1000)
    args = ap.parse_args()
    from srg.files import write_json_atomic
    from srg.provenance import provenance
    from srg.synthetic import Design, coverage, drop_contrast_coverage, drop_coverage

    designs = [(Design("TSR", 0.5), None), (Design("TSR", 1.5), None), (Design("TSR", -1.0, 1.5), None),
               (Design("TSR", 0.5, 0.3), None), (Design("GSR", 0.5), None), (Design("GSR", 1.0), None),
               (Design("TSR"), -0.5), (Design("GSR"), -0.5), (Design("TSR", 1.5), -0.5),
               (Design("TSR", seeds=3), None), (Design("TSR", seeds=3, seed_sd=0.5), None),
               (Design("TSR", seeds=2, seed_sd=0.3), None), (Design("TSR", seeds=2, seed_sd=0.8), None),
               (Design("TSR", seeds=5, seed_sd=0.8), None)]
    results = []
    for i, (design, diff) in enumerate(designs):
        r = coverage(design, draws=args.draws, seed=100 + i, difference_by=diff)
        if design.metric == "TSR" and diff is None:
            r["naive_pooled_wilson_coverage"] = naive_tsr_coverage(design, args.draws, 100 + i)
        results.append(r)
        print(json.dumps(r), file=sys.stderr)
    contrasts = []
    for i, (design, drop_sd) in enumerate([(Design("TSR"), 0.0), (Design("TSR", seeds=3, seed_sd=0.3), 0.0),
                                           (Design("TSR", seeds=3, seed_sd=0.3), 0.6),
                                           (Design("GSR", seeds=3, seed_sd=0.3), 0.6)]):
        r = drop_contrast_coverage(design, drop_sd, draws=args.draws, seed=200 + i)
        r["seed_blind_coverage"] = drop_contrast_coverage(design, drop_sd, draws=args.draws, seed=200 + i,
                                                          contrast=seed_blind_contrast)["coverage"]
        contrasts.append(r)
        print(json.dumps(r), file=sys.stderr)
    drop_intervals = []
    for i, (design, drop, drop_sd) in enumerate([
            (Design("TSR"), -1.0, 0.0), (Design("TSR", seeds=3, seed_sd=0.3), -1.0, 0.0),
            (Design("TSR", seeds=3, seed_sd=0.8), -1.0, 0.0), (Design("TSR", seeds=3, seed_sd=0.3), -1.0, 0.6),
            (Design("TSR", seeds=3, seed_sd=0.3), -1.0, 1.0), (Design("TSR", 2.0, seeds=3, seed_sd=0.5), -2.5, 0.3),
            (Design("TSR", seeds=3, seed_sd=0.5), -3.5, 0.0), (Design("GSR", seeds=3, seed_sd=0.5), -1.0, 0.3),
            (Design("GSR", seeds=3, seed_sd=0.5), -3.0, 0.0)]):
        r = drop_coverage(design, drop, drop_sd, draws=args.draws, seed=300 + i)
        blind = drop_coverage(design, drop, drop_sd, draws=args.draws, seed=300 + i, same_models=False)
        r["seed_blind_coverage"], r["seed_blind_mean_width"] = blind["coverage"], blind["mean_width"]
        drop_intervals.append(r)
        print(json.dumps(r), file=sys.stderr)
    out = SOURCE / "results" / "checks" / "interval_coverage.json"
    write_json_atomic(out, {"command": "python repro/probes/interval_coverage.py " + " ".join(sys.argv[1:]),
                            "nominal": 0.95, "results": results, "drops": drop_intervals,
                            "drop_contrasts": contrasts,
                            "provenance": provenance(draws=args.draws)})
    print(json.dumps({"out": str(out), "coverage": [r["coverage"] for r in results],
                      "drop_coverage": [(r["coverage"], r["seed_blind_coverage"]) for r in drop_intervals],
                      "drop_contrast_coverage": [(r["coverage"], r["seed_blind_coverage"]) for r in contrasts]}))


if __name__ == "__main__":
    main()
