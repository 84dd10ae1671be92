"""The intervals of Table 1 under the sweep's paired design: each must cover what it claims.

Coverage is checked on synthetic sweeps with a known per-scene effect (srg/synthetic.py): 1,000
draws each, the 95% interval must cover the truth in 93-97% of them (a correct interval lands
outside that band about once in 250 such tests; a naive one, treating 200 episodes of an AVG as
independent, lands far below it, as the first test shows)."""

import math

import numpy as np
import pytest

from srg.exposures import EXPOSURES_MS
from srg.stats import estimate, paired_difference, peak_support, wilson
from srg.synthetic import EXPOSURE_EFFECT, Design, ShapeDesign, coverage, draw, shape_coverage, true_value


def _in_band(result):
    assert 0.93 <= result["coverage"] <= 0.97, result


def test_treating_an_avgs_episodes_as_independent_undercovers():
    """The reason for the clustered interval: Wilson on 200 pooled episodes misses the truth far
    more often than 5% when scenes differ as much as they do in the sweeps."""
    rng = np.random.default_rng(0)
    design = Design("TSR", scene_sd=1.5)
    truth, covered = true_value(design), 0
    for _ in range(1000):
        cells = draw(rng, design)[0][0]
        k = sum(s for s, _ in cells.values())
        lo, hi = wilson(k, len(cells))
        covered += lo <= truth <= hi
    assert covered / 1000 < 0.90


@pytest.mark.parametrize("design", [Design("TSR", logit=0.5), Design("TSR", logit=1.5)], ids=str)
def test_tsr_avg_interval_covers_at_its_nominal_rate(design):
    _in_band(coverage(design, draws=1000, seed=1))


@pytest.mark.parametrize("design", [Design("GSR", logit=0.5), Design("GSR", logit=1.0)], ids=str)
def test_gsr_avg_interval_covers_at_its_nominal_rate(design):
    _in_band(coverage(design, draws=1000, seed=2))


@pytest.mark.parametrize("metric", ["TSR", "GSR"])
def test_paired_difference_interval_covers_at_its_nominal_rate(metric):
    _in_band(coverage(Design(metric), draws=1000, seed=3, difference_by=-0.5))


def test_pairing_narrows_a_difference_on_shared_scenes():
    """Two variants on the same scenes: the paired interval is narrower than the one that takes
    the two AVGs as independent (correlation 0)."""
    rng = np.random.default_rng(4)
    design = Design("TSR", scene_sd=1.5)
    a, scene = draw(rng, design)
    b, _ = draw(rng, design.shifted(-0.5), scene)
    ea, eb = estimate(a, EXPOSURES_MS), estimate(b, EXPOSURES_MS)
    _, lo, hi = paired_difference(ea, eb)
    (l1, u1), (l2, u2) = ea.interval, eb.interval
    independent = np.hypot(ea.value - l1, u2 - eb.value) + np.hypot(u1 - ea.value, eb.value - l2)
    assert hi - lo < 0.8 * independent


def test_pooled_seeds_interval_grows_with_the_seed_spread_and_covers():
    same = coverage(Design("TSR", seeds=3, seed_sd=0.0), draws=1000, seed=5)
    spread = coverage(Design("TSR", seeds=3, seed_sd=0.5), draws=1000, seed=5)
    _in_band(same)
    _in_band(spread)
    assert spread["mean_width"] > 1.3 * same["mean_width"]


def test_one_seed_one_exposure_reduces_to_the_trials_sample_variance():
    cells = {0: {(100.0, i): (int(i % 3 == 0), 1) for i in range(20)}}
    e = estimate(cells, [100])
    y = np.array([int(i % 3 == 0) for i in range(20)], float)
    assert e.value == pytest.approx(y.mean())
    assert e.variance == pytest.approx(y.var(ddof=1) / 20)
    assert e.seeds == 1 and e.var_seed == 0 and e.df == 19


def test_an_exposure_without_attempts_has_no_estimate():
    cells = {0: {(10.0, 0): (0, 0), (10.0, 1): (0, 0), (100.0, 0): (1, 2), (100.0, 1): (0, 1)}}
    assert estimate(cells, [10, 100]) is None
    assert estimate(cells, [100]).value == pytest.approx(1 / 3)


def test_every_outcome_the_same_keeps_an_interval_of_positive_width():
    cells = {0: {(float(e), i): (1, 1) for e in EXPOSURES_MS for i in range(20)}}
    e = estimate(cells, EXPOSURES_MS)
    lo, hi = e.interval
    assert e.value == 1 and hi == 1 and 0.9 < lo < 1


@pytest.mark.parametrize("seeds, drop_sd", [(1, 0.0), (3, 0.0), (3, 0.6)])
def test_a_difference_of_drops_covers_when_seeds_transfer_unequally(seeds, drop_sd):
    """The cross-simulator claim's contrast, (A − A′) − (B − B′) with A′, B′ the same trained
    models elsewhere: a training seed that drops more than its siblings is part of its model's
    drop, and the interval covers with it. The trials' spread alone covers 57% in the last
    design (repro/probes/interval_coverage.py); with three seeds the seed part rests on two degrees of
    freedom and covers about 92.5% there (seven runs of 1,000 draws: 91.9-93.3%), a little under
    nominal, hence the wider band. No interval is wider than a difference of rates can be."""
    from srg.synthetic import drop_contrast_coverage

    result = drop_contrast_coverage(Design("TSR", seeds=seeds, seed_sd=0.3 if seeds > 1 else 0.0), drop_sd,
                                    draws=1000, seed=6)
    assert 0.91 <= result["coverage"] <= 0.97, result
    assert result["mean_width"] < 1.0, result


@pytest.mark.parametrize("seeds, seed_sd, drop_sd", [(1, 0.0, 0.0), (3, 0.8, 0.0), (3, 0.3, 0.6)])
def test_a_models_drop_with_its_seeds_paired_covers(seeds, seed_sd, drop_sd):
    """One model's drop to the other simulator, its training seeds evaluated in both. A seed
    that does well in one simulator does well in the other, so its luck cancels in the drop:
    pairing the seeds keeps coverage and, when the seeds transfer alike, is far narrower than the
    trials' correlation alone (repro/probes/interval_coverage.py: 0.17 against 0.55 wide in the
    second design). With three seeds, Student's t at their two degrees of freedom makes it a
    little conservative there (about 0.98), hence the band."""
    from srg.synthetic import drop_coverage

    design = Design("TSR", seeds=seeds, seed_sd=seed_sd)
    paired = drop_coverage(design, -1.0, drop_sd, draws=1000, seed=7)
    assert 0.93 <= paired["coverage"] <= 0.99, paired
    if seeds > 1 and drop_sd == 0:
        blind = drop_coverage(design, -1.0, drop_sd, draws=1000, seed=7, same_models=False)
        assert paired["mean_width"] < 0.5 * blind["mean_width"], (paired, blind)


def test_a_one_seed_drop_is_the_same_paired_or_not():
    """With one training seed there is no seed part: the correlation the difference's variance
    implies is the trials' own."""
    rng = np.random.default_rng(8)
    design = Design("TSR", scene_sd=1.5)
    a, scene = draw(rng, design)
    b, _ = draw(rng, design.shifted(-1.0), scene)
    ea, eb = estimate(a, EXPOSURES_MS), estimate(b, EXPOSURES_MS)
    assert paired_difference(ea, eb, same_models=True) == pytest.approx(paired_difference(ea, eb))


def test_a_drop_of_models_with_other_seeds_is_refused():
    rng = np.random.default_rng(9)
    a, scene = draw(rng, Design("TSR", seeds=3, seed_sd=0.3))
    b, _ = draw(rng, Design("TSR", seeds=2, seed_sd=0.3), scene)
    with pytest.raises(ValueError, match="training seeds differ"):
        paired_difference(estimate(a, EXPOSURES_MS), estimate(b, EXPOSURES_MS), same_models=True)


def test_satterthwaite_keeps_at_least_the_fewest_degrees_of_freedom_of_its_positive_terms():
    from srg.stats import _satterthwaite

    # a seed part barely above zero: MS_seed just over MS_residual, both large against the trials'
    assert _satterthwaite([(1e-4, 19), (0.02, 2), (-0.0199, 38)]) == 2.0
    assert _satterthwaite([(1e-4, 19)]) == pytest.approx(19.0)
    one, two = (0.01, 19), (0.01, 19)
    assert _satterthwaite([one, two]) == pytest.approx(38.0)  # the formula itself where it is sound


# The r of two curves (shapes, rankings): the trials' noise pulls an observed r toward 0, so the
# reports correct it for that noise (srg.stats.pearson_agreement). Its percentile bootstrap
# interval covers about 92% at 20 trials (results/checks/r_coverage.json: 91.5-96% over nine
# designs, 78% where the curve barely rises above its noise), so the band here is 88-98% over
# 300 draws.
PAPER_DP_PICKBIG = (0.09, 0.19, 0.27, 0.53, 0.59, 0.87, 0.68, 0.39, 0.33, 0.28)


@pytest.mark.parametrize("design", [ShapeDesign(fixed=PAPER_DP_PICKBIG),
                                    ShapeDesign(other_effect=EXPOSURE_EFFECT, other_logit=-0.5)],
                         ids=["against the paper's curve", "against the same shape on the same scenes"])
def test_the_noise_corrected_r_covers_the_true_r_where_the_observed_r_falls_short(design):
    result = shape_coverage(design, draws=300, seed=11)
    assert 0.88 <= result["coverage"] <= 0.98, result
    assert result["undefined_share"] == 0.0, result  # these curves rise well above their noise
    assert result["mean_observed_r"] < result["truth"] - 0.09, result  # why the correction


def test_a_flat_curve_often_has_no_r_and_otherwise_a_wide_interval_and_an_exact_line_keeps_its_r():
    from srg.stats import pearson_agreement

    rng = np.random.default_rng(12)
    results = [pearson_agreement((rng.random((10, 20)) < 0.5).astype(float), np.linspace(0, 1, 10))
               for _ in range(100)]  # ten exposures of one true rate: no shape at all
    undefined = [r for r in results if math.isnan(r["pearson_r_corrected"])]
    assert all(all(map(math.isnan, r["pearson_r_corrected_ci"])) for r in undefined)
    assert 0.3 <= len(undefined) / len(results) <= 0.8  # its spread is at or below the noise's about half the time
    widths = [r["pearson_r_corrected_ci"][1] - r["pearson_r_corrected_ci"][0] for r in results if r not in undefined]
    assert np.mean(widths) > 1.0
    assert not any(math.isnan(r["pearson_r"]) for r in results)  # the observed r exists, and says nothing
    # first k of 20 trials succeed at the k-th exposure: a straight line, against itself reversed
    line = np.array([[float(i < k) for i in range(20)] for k in range(0, 20, 2)])
    assert pearson_agreement(line, line[::-1])["pearson_r_corrected"] == -1.0
    # against a fixed curve equal to its own means, the correction overshoots 1 (its spread less the
    # noise is below the covariance) and is clipped; against itself, trial for trial, it is 1 exactly
    assert pearson_agreement(line, line.mean(1))["pearson_r_corrected_clipped"]
    assert not pearson_agreement(line, line)["pearson_r_corrected_clipped"]
    assert not any(r["pearson_r_corrected_clipped"] for r in undefined)
    # blocks of separate trials (two tasks) pair block by block; under three points there is no r
    two = pearson_agreement([line[:5], line[5:, :10]], [line[:5], line[5:, :10]])
    assert two["pearson_r_corrected"] == 1.0 and two["pearson_r_corrected_ci"][1] == 1.0
    assert math.isnan(pearson_agreement(line[:2], [0.0, 1.0])["pearson_r_corrected"])


def test_outcomes_that_do_not_pair_are_refused():
    from srg.stats import pearson_agreement

    x = np.zeros((10, 20))
    with pytest.raises(ValueError, match="same shapes"):
        pearson_agreement(x, np.zeros((10, 19)))
    with pytest.raises(ValueError, match="one rate per point"):
        pearson_agreement(x, np.zeros(9))
    with pytest.raises(ValueError, match="points, trials"):
        pearson_agreement(np.zeros(10), np.zeros(10))


def test_a_clear_peak_keeps_its_share_of_resamples_and_a_flat_curve_does_not():
    rng = np.random.default_rng(3)
    clear = (rng.random((10, 20)) < 0.2).astype(float)
    clear[6] = (np.arange(20) < 18).astype(float)  # 90% at one exposure, about 20% elsewhere
    assert peak_support(clear, [6]) > 0.99
    flat = (rng.random((10, 20)) < 0.5).astype(float)
    top = int(flat.mean(1).argmax())
    assert peak_support(flat, [top]) < 0.6  # any of ten exposures could come out top
    assert peak_support(flat, list(range(10))) == 1.0  # every resample peaks somewhere


def test_a_peak_outside_the_exposures_or_outcomes_without_trials_are_refused():
    with pytest.raises(ValueError, match="peaks among the exposures"):
        peak_support(np.zeros((10, 20)), [10])
    with pytest.raises(ValueError, match="peaks among the exposures"):
        peak_support(np.zeros((10, 20)), [])
    with pytest.raises(ValueError, match="exposures x trials"):
        peak_support(np.zeros(10), [0])
