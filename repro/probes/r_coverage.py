"""How often the reports' 95% interval of a Pearson r (a curve's shape against the paper's or
across the simulators, a ranking) covers the true r, on synthetic sweeps of known expected
curves (srg/synthetic.py, ShapeDesign), against the interval the reports gave before: the
percentile bootstrap of the observed r, which the trials' noise pulls toward 0.

    python repro/probes/r_coverage.py [--draws 400]

Writes results/checks/r_coverage.json: per design (the model's curve, how far it varies next to
the trials' noise, and whether it is compared with a fixed curve or with a second model on the
same scenes), the true r, the coverage, mean width and undefined share of
`srg.stats.pearson_agreement`'s interval of the noise-corrected r, the mean observed r, and the
observed-r interval's coverage; and per design of an ordering (five models' true AVGs against
the paper's), the coverage of the reports' MMRV interval (the percentile bootstrap of the
observed MMRV) and of the AVGs' noise-corrected r. tests/test_stats.py asserts two of the
shape designs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().parents[2]
PAPER_DP_PICKBIG = (0.09, 0.19, 0.27, 0.53, 0.59, 0.87, 0.68, 0.39, 0.33, 0.28)  # Table 1, DP PickBig TSR
# Table 1's AVG TSR of DP, +Depth, +AugFusion, +GraspPrompt and Ours: PickBig, PickGoods
PAPER_AVG_PICKBIG = (0.42, 0.76, 0.67, 0.72, 0.82)
PAPER_AVG_PICKGOODS = (0.07, 0.14, 0.07, 0.20, 0.47)
# (true AVGs of five models, the paper's): its levels; its order a third as spread (simulated
# rates sit lower and closer); the order broken by close models; PickGoods-like low rates
RANKING_DESIGNS = [(PAPER_AVG_PICKBIG, PAPER_AVG_PICKBIG),
                   (tuple(round(0.3 + (p - 0.42) / 3, 4) for p in PAPER_AVG_PICKBIG), PAPER_AVG_PICKBIG),
                   ((0.45, 0.40, 0.38, 0.40, 0.42), PAPER_AVG_PICKBIG),
                   ((0.06, 0.05, 0.05, 0.07, 0.10), PAPER_AVG_PICKGOODS)]


def observed_r_coverage(design, draws: int, seed: int) -> float:
    """The interval the reports gave before: 95% percentile bootstrap of the observed r."""
    from srg.stats import BOOTSTRAP_RESAMPLES
    from srg.synthetic import draw_shape, true_shape_r

    def r(x, y):
        x, y = x - x.mean(-1, keepdims=True), y - y.mean(-1, keepdims=True)
        den = np.sqrt((x * x).sum(-1) * (y * y).sum(-1))
        return np.where(den > 0, (x * y).sum(-1) / np.where(den > 0, den, 1), 0.0)

    rng = np.random.default_rng(seed)
    truth, covered = true_shape_r(design), 0
    for _ in range(draws):
        x, y = draw_shape(rng, design)
        idx = rng.integers(0, x.shape[1], (BOOTSTRAP_RESAMPLES, x.shape[1]))
        rs = r(x[:, idx].mean(-1).T, y[:, idx].mean(-1).T if y.ndim == 2 else y)
        lo, hi = np.quantile(rs, [0.025, 0.975])
        covered += lo <= truth <= hi
    return covered / draws


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--draws", type=int, default=400)
    args = ap.parse_args()
    from srg.files import write_json_atomic
    from srg.provenance import provenance
    from srg.synthetic import EXPOSURE_EFFECT, RISING_EFFECT, ShapeDesign, ranking_coverage, shape_coverage

    half = tuple(0.5 * e for e in EXPOSURE_EFFECT)
    designs = [ShapeDesign(fixed=PAPER_DP_PICKBIG, scale=2.0), ShapeDesign(fixed=PAPER_DP_PICKBIG),
               ShapeDesign(fixed=PAPER_DP_PICKBIG, scale=0.5), ShapeDesign(fixed=PAPER_DP_PICKBIG, scale=0.25),
               ShapeDesign(fixed=PAPER_DP_PICKBIG, logit=-2.5),
               ShapeDesign(effect=RISING_EFFECT, logit=0.0, fixed=PAPER_DP_PICKBIG),
               ShapeDesign(other_effect=EXPOSURE_EFFECT, other_logit=-0.5),
               ShapeDesign(scale=0.5, other_effect=half, other_logit=-1.0),
               ShapeDesign(effect=RISING_EFFECT, logit=0.0, other_effect=EXPOSURE_EFFECT, other_logit=0.0),
               ShapeDesign(effect=RISING_EFFECT, logit=0.0, other_effect=tuple(-e for e in RISING_EFFECT),
                           other_logit=-1.0)]
    results = []
    for i, design in enumerate(designs):
        r = shape_coverage(design, draws=args.draws, seed=400 + i)
        r["other_logit"] = design.other_logit if design.fixed is None else None
        r["observed_r_interval_coverage"] = observed_r_coverage(design, args.draws, 400 + i)
        results.append(r)
        print(json.dumps(r), file=sys.stderr)
    rankings = []
    for i, (rates, reference) in enumerate(RANKING_DESIGNS):
        r = ranking_coverage(rates, reference, draws=args.draws, seed=500 + i)
        rankings.append(r)
        print(json.dumps(r), file=sys.stderr)
    out = SOURCE / "results" / "checks" / "r_coverage.json"
    write_json_atomic(out, {"command": "python repro/probes/r_coverage.py " + " ".join(sys.argv[1:]), "nominal": 0.95,
                            "fixed_curve": list(PAPER_DP_PICKBIG), "results": results, "rankings": rankings,
                            "provenance": provenance(draws=args.draws)})
    print(json.dumps({"out": str(out), "coverage": [round(r["coverage"], 3) for r in results],
                      "observed_r_interval_coverage": [r["observed_r_interval_coverage"] for r in results],
                      "ranking_mmrv_coverage": [r["mmrv_coverage"] for r in rankings],
                      "ranking_r_coverage": [r["r_coverage"] for r in rankings]}))


if __name__ == "__main__":
    main()
