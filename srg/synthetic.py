"""Synthetic sweeps with a known truth, to check that an interval covers what it claims.

A design draws a sweep as the harness runs one: N trials (scenes) shared by every exposure and
variant, each scene with its own difficulty (a logit offset), each training seed with its own
offset, and per episode a success (TSR) or a few grasp attempts whose successes share the
episode's luck (GSR). The truth is the expectation over scenes and seeds of what the estimator
estimates: the mean over exposures of the per-exposure rate (for GSR a ratio of expected
successes to expected attempts). tests/test_stats.py and repro/probes/interval_coverage.py draw from
here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq
from scipy.special import expit

from srg.exposures import EXPOSURES_MS
from srg.stats import Cells, estimate, paired_contrast, paired_difference

# A DP-like exposure curve in logits: worst at the extremes, best mid-range.
EXPOSURE_EFFECT = (-2.0, -1.2, -0.3, 0.4, 0.6, 0.6, 0.5, 0.1, -0.8, -1.3)


@dataclass(frozen=True)
class Design:
    metric: str = "TSR"  # TSR or GSR
    logit: float = 0.5  # the model's overall level
    scene_sd: float = 1.0  # how much scenes differ (shared by every variant and exposure)
    seed_sd: float = 0.0  # how much training seeds differ
    trials: int = 20
    seeds: int = 1

    def shifted(self, by: float) -> "Design":
        return replace(self, logit=self.logit + by)


def _episodes(rng, design: Design, scene: np.ndarray, seed_offset) -> tuple[np.ndarray, np.ndarray]:
    """(successes, attempts), each (scenes, exposures); `seed_offset` a number or one per scene."""
    logits = design.logit + np.reshape(seed_offset, (-1, 1)) + np.asarray(EXPOSURE_EFFECT)[None, :] + scene[:, None]
    if design.metric == "TSR":
        return (rng.random(logits.shape) < expit(logits)).astype(int), np.ones(logits.shape, int)
    # a tenth of the episodes never closes on the object; harder scenes draw more re-grasps
    attempts = np.where(rng.random(logits.shape) < 0.1, 0,
                        1 + rng.poisson(np.exp(-0.3 * scene)[:, None] * np.ones((1, logits.shape[1]))))
    luck = rng.normal(0.0, 0.7, logits.shape)  # an episode's attempts succeed or fail together
    return rng.binomial(attempts, expit(logits + luck)), attempts


def draw(rng, design: Design, scene: np.ndarray | None = None,
         offsets: np.ndarray | None = None) -> tuple[dict[int, Cells], np.ndarray]:
    """One synthetic sweep of one model: {training seed: cells}, and the scene offsets (pass them
    to a second model's draw for a paired comparison). `offsets`: each training seed's logit
    offset (the same trained models evaluated again), else drawn from the design's seed_sd."""
    scene = rng.normal(0.0, design.scene_sd, design.trials) if scene is None else scene
    by_seed = {}
    for seed in range(design.seeds):
        if offsets is not None:
            offset = offsets[seed]
        else:
            offset = rng.normal(0.0, design.seed_sd) if design.seeds > 1 or design.seed_sd > 0 else 0.0
        s, a = _episodes(rng, design, scene, offset)
        by_seed[seed] = {(float(e), i): (int(s[i, j]), int(a[i, j]))
                         for i in range(design.trials) for j, e in enumerate(EXPOSURES_MS)}
    return by_seed, scene


def true_value(design: Design, samples: int = 400_000, seed: int = 12345) -> float:
    """The estimand by Monte Carlo over scenes and seeds (each sample its own scene and seed)."""
    rng = np.random.default_rng(seed)
    scene = rng.normal(0.0, design.scene_sd, samples)
    offsets = rng.normal(0.0, design.seed_sd, samples)
    if design.metric == "TSR":  # the expected rate itself, no need to draw the episodes
        return float(expit(design.logit + offsets[:, None] + np.asarray(EXPOSURE_EFFECT)[None, :]
                           + scene[:, None]).mean())
    s, a = _episodes(rng, design, scene, offsets)
    return float(np.mean(s.sum(0) / a.sum(0)))


def coverage(design: Design, draws: int = 1000, seed: int = 0, difference_by: float | None = None) -> dict:
    """How often the 95% interval of the AVG (or, with `difference_by`, of the paired difference
    between `design` and `design` shifted by that many logits) covers the truth, over `draws`
    synthetic sweeps; with the mean width."""
    rng = np.random.default_rng(seed)
    exposures = list(EXPOSURES_MS)
    truth = true_value(design)
    other = None
    if difference_by is not None:
        other = design.shifted(difference_by)
        truth -= true_value(other)
    covered, widths = 0, []
    for _ in range(draws):
        cells, scene = draw(rng, design)
        a = estimate(cells, exposures)
        if other is None:
            lo, hi = a.interval
        else:
            _, lo, hi = paired_difference(a, estimate(draw(rng, other, scene)[0], exposures))
        covered += lo <= truth <= hi
        widths.append(hi - lo)
    return {"metric": design.metric, "logit": design.logit, "scene_sd": design.scene_sd, "seed_sd": design.seed_sd,
            "seeds": design.seeds, "trials": design.trials, "difference_by": difference_by, "truth": round(truth, 5),
            "draws": draws, "coverage": covered / draws, "mean_width": round(float(np.mean(widths)), 4)}


def _true_drop(design: Design, drop: float, drop_sd: float) -> float:
    """The truth of A − A′: A′ the same trained seeds elsewhere, shifted by `drop` logits plus each
    seed's own N(0, drop_sd), so its seeds spread by the two sds together."""
    elsewhere = replace(design.shifted(drop), seed_sd=float(np.hypot(design.seed_sd, drop_sd)))
    return true_value(design) - true_value(elsewhere)


def _draw_here_and_elsewhere(rng, design: Design, drop: float, drop_sd: float, scene: np.ndarray) -> tuple:
    """The estimates of one model (`design.seeds` trained seeds, offsets N(0, design.seed_sd)) on
    `scene` and of the same trained seeds evaluated again elsewhere (`_true_drop`'s A′)."""
    exposures = list(EXPOSURES_MS)
    offsets = rng.normal(0.0, design.seed_sd, design.seeds)
    moved = offsets + rng.normal(0.0, drop_sd, design.seeds)
    here = estimate(draw(rng, design, scene, offsets)[0], exposures)
    elsewhere = estimate(draw(rng, design.shifted(drop), scene, moved)[0], exposures)
    return here, elsewhere


def drop_coverage(design: Design, drop: float, drop_sd: float, draws: int = 1000, seed: int = 0,
                  same_models: bool = True) -> dict:
    """How often the 95% interval of one model's drop, A − A′, covers the truth: A trained with
    `design.seeds` seeds (offsets N(0, design.seed_sd)) and evaluated on N trials, A′ the same
    trained seeds evaluated again elsewhere, shifted by `drop` logits plus each seed's own
    N(0, drop_sd). `same_models`: pair the seeds (`paired_difference(..., same_models=True)`, as
    the cross-simulator report does), or not (the correlation of the trials alone)."""
    rng = np.random.default_rng(seed)
    truth = _true_drop(design, drop, drop_sd)
    covered, widths = 0, []
    for _ in range(draws):
        scene = rng.normal(0.0, design.scene_sd, design.trials)
        own, other = _draw_here_and_elsewhere(rng, design, drop, drop_sd, scene)
        _, lo, hi = paired_difference(own, other, same_models=same_models)
        covered += lo <= truth <= hi
        widths.append(hi - lo)
    return {"metric": design.metric, "logit": design.logit, "seeds": design.seeds, "seed_sd": design.seed_sd,
            "drop": drop, "drop_sd": drop_sd, "truth": round(truth, 5), "draws": draws,
            "coverage": covered / draws, "mean_width": round(float(np.mean(widths)), 4)}


def drop_contrast_coverage(design: Design, drop_sd: float, draws: int = 1000, seed: int = 0,
                           drops: tuple[float, float] = (-1.0, -0.3), contrast=paired_contrast) -> dict:
    """How often the 95% interval of (A − A′) − (B − B′) covers the truth: models A and B, each
    trained with `design.seeds` seeds (offsets N(0, design.seed_sd)), evaluated on the same trials
    and then again (A′, B′: the same trained models elsewhere, shifted by `drops` logits, plus
    each seed's own N(0, drop_sd): a training seed that transfers worse than its siblings). The
    cross-simulator claim's "drops more than the full model", with the truth by Monte Carlo.
    `contrast`: the interval to check (`srg.stats.paired_contrast`, or another of its signature)."""
    rng = np.random.default_rng(seed)
    models = [(design, drops[0], 1), (design.shifted(0.5), drops[1], -1)]  # (A, its drop, sign), B
    truth = sum(sign * _true_drop(own, drop, drop_sd) for own, drop, sign in models)
    covered, widths = 0, []
    for _ in range(draws):
        scene = rng.normal(0.0, design.scene_sd, design.trials)
        estimates = []
        for own, drop, _ in models:
            estimates.extend(_draw_here_and_elsewhere(rng, own, drop, drop_sd, scene))
        _, lo, hi = contrast(estimates, [1, -1, -1, 1])
        covered += lo <= truth <= hi
        widths.append(hi - lo)
    return {"metric": design.metric, "seeds": design.seeds, "seed_sd": design.seed_sd, "drop_sd": drop_sd,
            "drops": list(drops), "truth": round(truth, 5), "draws": draws, "coverage": covered / draws,
            "mean_width": round(float(np.mean(widths)), 4)}


# -------------------------------------------------------- the r of two curves (shapes, rankings)

# A curve that rises with the exposure, for a shape that is not the DP-like one.
RISING_EFFECT = tuple(float(x) for x in np.round(np.linspace(-1.5, 1.0, len(EXPOSURES_MS)), 3))


@dataclass(frozen=True)
class ShapeDesign:
    """Two exposure curves (TSR) whose agreement a report measures by a Pearson r: a model's, of
    per-exposure logits `effect` around `logit`, against either a second model's on the same
    scenes (`other_effect` around `other_logit`: the same variant in the other simulator) or a
    fixed curve of rates (`fixed`: the paper's). `scale` multiplies the model's effect: the
    smaller it is, the less the true curve varies next to the trials' noise."""
    effect: tuple = EXPOSURE_EFFECT
    logit: float = 0.5
    scale: float = 1.0
    other_effect: tuple | None = None
    other_logit: float = 0.5
    fixed: tuple | None = None
    scene_sd: float = 1.0
    trials: int = 20

    def curves(self, scene: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Per-(exposure, scene) success probabilities of the model and of the other, if any."""
        own = expit(self.logit + self.scale * np.asarray(self.effect)[:, None] + scene[None, :])
        if self.other_effect is None:
            return own, None
        return own, expit(self.other_logit + np.asarray(self.other_effect)[:, None] + scene[None, :])


def true_shape_r(design: ShapeDesign, samples: int = 200_000, seed: int = 12345) -> float:
    """The Pearson r of the two expected curves (over scenes), by Monte Carlo."""
    from srg.stats import pearson

    own, other = design.curves(np.random.default_rng(seed).normal(0.0, design.scene_sd, samples))
    return pearson(own.mean(1), other.mean(1) if other is not None else design.fixed)


def draw_shape(rng, design: ShapeDesign) -> tuple[np.ndarray, object]:
    """One sweep's per-trial outcomes of the model, (exposures, trials), and of the other model
    on the same scenes or the fixed curve."""
    own, other = design.curves(rng.normal(0.0, design.scene_sd, design.trials))
    x = (rng.random(own.shape) < own).astype(float)
    return x, (rng.random(other.shape) < other).astype(float) if other is not None else np.asarray(design.fixed)


def shape_coverage(design: ShapeDesign, draws: int = 400, seed: int = 0) -> dict:
    """How often the 95% interval of the noise-corrected r (`srg.stats.pearson_agreement`) covers
    the true r, among the draws that have one (the others report no r: their curve is flat
    within its noise); with the share of those, the mean width, and the mean observed r."""
    from srg.stats import pearson_agreement

    rng = np.random.default_rng(seed)
    truth = true_shape_r(design)
    covered, defined, widths, observed = 0, 0, [], []
    for _ in range(draws):
        r = pearson_agreement(*draw_shape(rng, design))
        observed.append(r["pearson_r"])
        lo, hi = r["pearson_r_corrected_ci"]
        if not np.isnan(r["pearson_r_corrected"]):
            defined += 1
            covered += lo <= truth <= hi
            widths.append(hi - lo)
    return {"effect": "exposure" if design.effect == EXPOSURE_EFFECT else "rising", "scale": design.scale,
            "logit": design.logit, "against": "fixed curve" if design.fixed is not None else "paired curve",
            "truth": round(truth, 4), "draws": draws, "coverage": covered / max(defined, 1),
            "undefined_share": round(1 - defined / draws, 4),
            "mean_width": round(float(np.mean(widths)), 4) if widths else None,
            "mean_observed_r": round(float(np.nanmean(observed)), 4)}


def _expected_avg(level: float, scene: np.ndarray) -> float:
    """The expected AVG TSR of a model at logit `level` over `scene` offsets."""
    return float(expit(level + np.asarray(EXPOSURE_EFFECT)[None, :] + scene[:, None]).mean())


def _level_for(rate: float, scene: np.ndarray) -> float:
    """The logit level whose expected AVG TSR over `scene` offsets is `rate`."""
    return float(brentq(lambda level: _expected_avg(level, scene) - rate, -10.0, 10.0, xtol=1e-12))


def ranking_coverage(rates: tuple, reference: tuple, draws: int = 300, seed: int = 0, trials: int = 20,
                     scene_sd: float = 1.0) -> dict:
    """How often the reports' 95% intervals of an ordering cover its truth: models of true AVG TSR
    `rates` (DP-like exposure curves on the same scenes) against a fixed `reference` (the
    paper's AVGs), each draw's MMRV interval as `srg.report.paper_agreement` gives it (the
    percentile bootstrap of the observed MMRV over the trials) and its noise-corrected r's."""
    from srg.stats import bootstrap_interval, mmrv, pearson, pearson_agreement

    rng = np.random.default_rng(seed)
    many = np.random.default_rng(12345).normal(0.0, scene_sd, 100_000)
    levels = np.array([_level_for(r, many) for r in rates])
    truth_rates = [_expected_avg(lv, many) for lv in levels]
    ref = np.asarray(reference, float)
    true_mmrv, true_r = mmrv(ref, truth_rates), pearson(truth_rates, ref)
    hits = {"mmrv": 0, "r": 0}
    defined_r, observed = 0, []
    for _ in range(draws):
        scene = rng.normal(0.0, scene_sd, trials)
        p = expit(levels[:, None, None] + scene[None, :, None] + np.asarray(EXPOSURE_EFFECT)[None, None, :])
        per_trial = (rng.random(p.shape) < p).astype(float).mean(2)  # (models, trials): AVG of each trial
        observed.append(mmrv(ref, per_trial.mean(1)))
        lo, hi = bootstrap_interval(lambda i: mmrv(ref, per_trial[:, np.asarray(i, int)].mean(1)), (np.arange(trials),))
        hits["mmrv"] += lo <= true_mmrv <= hi
        r = pearson_agreement(per_trial, ref)
        if not np.isnan(r["pearson_r_corrected"]) and not np.isnan(true_r):
            defined_r += 1
            hits["r"] += r["pearson_r_corrected_ci"][0] <= true_r <= r["pearson_r_corrected_ci"][1]
    return {"rates": [round(x, 4) for x in truth_rates], "reference": list(reference), "draws": draws,
            "true_mmrv": round(true_mmrv, 4), "mean_observed_mmrv": round(float(np.mean(observed)), 4),
            "mmrv_coverage": hits["mmrv"] / draws, "true_r": None if np.isnan(true_r) else round(true_r, 4),
            "r_coverage": hits["r"] / defined_r if defined_r else None,
            "r_undefined_share": round(1 - defined_r / draws, 4)}


# ------------------------------------------------------------- whole sweeps, as episodes.csv rows

RATES = ("zero", "one", "mixed")  # `sweep_rows`' kinds of outcome: every episode fails, succeeds, or drawn


def sweep_rows(rng, *, tasks: tuple[str, ...], variants: tuple[str, ...], evaluated_in: str, trained_in: str,
               trials: int, seeds: int, exposures: tuple[float, ...], rate: str, preset: str = "smoke",
               split: str = "test", targets: dict[str, tuple[str, ...]] | None = None) -> list[dict]:
    """The rows a sweep of `srg eval` would append to episodes.csv (every field of
    `srg.store.EPISODE_FIELDS`), with outcomes drawn from a known truth rather than rolled out:
    each model (task, variant, training seed) on the same `trials` scenes at each of `exposures`.
    `rate`: "zero" (every episode fails, one attempt that misses), "one" (every episode succeeds at
    its first grasp), or "mixed" (a `Design` of the variant's own level, its trials' successes and
    grasp attempts drawn as `draw` draws them, some episodes with no attempt at all). `targets`:
    per task, the objects its trials ask for in turn (empty target otherwise). The reports'
    property tests (tests/test_report_grid.py) build every report from these."""
    if rate not in RATES:
        raise ValueError(f"rate {rate!r}: one of {', '.join(RATES)}")
    rows = []
    for task in tasks:
        scene = rng.normal(0.0, 1.0, trials)
        for level, variant in enumerate(variants):
            for seed in range(seeds):
                offset = rng.normal(0.0, 0.3)
                if rate == "mixed":
                    tsr_design = Design(metric="TSR", logit=-0.5 + 0.4 * level + offset, trials=trials)
                    gsr_design = Design(metric="GSR", logit=-0.5 + 0.4 * level + offset, trials=trials)
                    tsr, _ = _episodes(rng, tsr_design, scene, 0.0)
                    successes, attempts = _episodes(rng, gsr_design, scene, 0.0)
                    # an episode that succeeded grasped at least once
                    attempts = np.where(tsr == 1, np.maximum(attempts, 1), attempts)
                    successes = np.where(tsr == 1, np.maximum(successes, 1), np.minimum(successes, attempts))
                else:
                    shape = (trials, len(EXPOSURES_MS))
                    tsr = np.full(shape, int(rate == "one"))
                    attempts, successes = np.ones(shape, int), tsr.copy()
                for i in range(trials):
                    for exposure in exposures:
                        j = list(EXPOSURES_MS).index(float(exposure))
                        won = int(tsr[i, j])
                        ask = targets.get(task, ()) if targets else ()
                        rows.append({
                            "task": task, "sim": evaluated_in, "train_sim": trained_in, "variant": variant,
                            "train_seed": seed, "preset": preset, "split": split, "exposure_ms": f"{exposure:g}",
                            "trial": i, "seed": 2_000_000 + i, "placement": "synthetic",
                            "target": ask[i % len(ask)] if ask else "", "tsr": won,
                            "grasp_attempts": int(attempts[i, j]), "grasp_successes": int(successes[i, j]),
                            "air_closes": 0, "steps": 40, "sim_seconds": 4.0, "wall_seconds": 1.0,
                            "end_reason": "success" if won else "time_limit", "checkpoint": f"synthetic{seed}",
                            "git_commit": "synthetic", "device": "cpu",
                            "precision": "fp32"})
    return rows
