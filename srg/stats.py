"""Rates and their 95% intervals under the sweep's design.

Every variant and exposure of a sweep runs on the same trials (scenes): trial i starts from the
same placement, jitter and sensor noise everywhere. So the ten exposures of an AVG are not ten
independent samples, two variants' AVGs are paired, and a variant trained with several seeds
has the seed as an outer level above the trials. The unit of resampling is therefore the trial
and, above it, the training seed.

An estimate is a mean of per-exposure ratios, R_e = sum of successes / sum of attempts over the
exposure's trials (TSR: episodes, one attempt each; GSR: grasp successes over grasp attempts),
averaged over the exposures asked for, then over training seeds. Its variance is the analytic
cluster-robust variance with trials as clusters, by the delete-one-trial jackknife: each trial
gets a pseudo-value whose mean is the estimate, and a two-way (seed × trial) analysis of variance of the
pseudo-values splits the variance into a trial part and a seed part,

    Var = MS_trial / (S N) + max(0, MS_seed − MS_residual) / (S N),

so one seed reduces to the familiar s² / N of the trials' pseudo-values, and the seed part
grows with the seed-to-seed spread beyond what the trials' noise explains. Degrees of freedom
by Welch–Satterthwaite (N − 1 for the trials, S − 1 for the seeds); the interval is Wilson's at
the effective sample size p(1 − p) / Var with Student's t quantile, so it stays inside [0, 1].
A paired difference uses MOVER (Zou & Donner) on the two Wilson intervals with the two
estimates' correlation: for two models, the trials' (their seeds are independent trainings); for
one model evaluated twice (its drop from one simulator to the other), the correlation that the
variance of their trial-by-trial and seed-by-seed difference implies, since a seed that does well
in one simulator tends to do well in the other. A contrast of several estimates (how much more
one model drops than another when moved to the other simulator) combines their pseudo-values
trial by trial and, for the same training seeds, seed by seed (`paired_contrast`). Coverage is
checked by simulation in tests/test_stats.py and repro/probes/interval_coverage.py.

A model of one training seed has no seed part: its interval is about that trained model, and a
difference between it and a model of several seeds counts the latter's training luck only.

A single cell (one exposure, one seed) keeps Wilson's interval at its episodes (TSR) or at its
attempts' clustered effective size (GSR, `clustered_n_eff`).

Where a statistic does not exist for the data (a clustered interval from one trial of one
seed, a bootstrap over one trial, a correlation of flat rates) it is nan, never an error, and
carries the reason (`srg.undefined`) for the reports to footnote.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
from scipy import stats

from srg.undefined import FEW_POINTS, FLAT_RATES, ONE_TRIAL, ONE_TRIAL_BOOTSTRAP

Z95 = float(stats.norm.ppf(0.975))

# (exposure_ms, trial) -> (successes, attempts) of one model (one training seed), for one metric
Cells = dict[tuple[float, int], tuple[int, int]]


def wilson(k: float, n: float, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of k successes in n trials (n > 0; both may be fractional, as at an
    effective sample size, which scipy's `binomtest` does not take)."""
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(max(0.0, p * (1 - p) / n + z * z / (4 * n * n))) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def clustered_n_eff(k: float, n: float, sum_s2: float, sum_as: float, sum_a2: float) -> float:
    """The effective number of grasp attempts behind a GSR of k successes in n attempts that
    come in episodes (a_i attempts, s_i successes in episode i; the sums are Σ s_i², Σ a_i s_i,
    Σ a_i²). Attempts of one episode are not independent: a policy that misses a grasp tends to
    miss the re-grasp. The ratio's cluster-robust (linearisation) variance
    v = Σ_i (s_i − R a_i)² / n², R = k / n, read as a sample size R(1 − R) / v: exactly n when
    every episode makes one attempt, less when the attempts cluster; never more than n, and n
    where v is 0 (R is 0 or 1, or every episode has the same rate)."""
    R = k / n
    v = (sum_s2 - 2 * R * sum_as + R * R * sum_a2) / (n * n)
    if v <= 1e-12 or R <= 0 or R >= 1:
        return float(n)
    return min(float(n), R * (1 - R) / v)


def _seed_pseudo_values(cells: Cells, exposures: list[float]) -> tuple[float, dict[int, float], float] | None:
    """(the seed's estimate, each trial's pseudo-value, total attempts) over `exposures`; None
    when an exposure has no attempt (no rate to average). The pseudo-values' mean over the
    seed's trials is (about) its estimate, and their spread / N is the estimate's variance."""
    trials = sorted({i for (e, i) in cells if e in exposures})
    if not trials:
        return None
    index = {i: j for j, i in enumerate(trials)}
    N, J = len(trials), len(exposures)
    s, a = np.zeros((N, J)), np.zeros((N, J))
    for (e, i), (k, n) in cells.items():
        if e in exposures:
            col = exposures.index(e)
            s[index[i], col], a[index[i], col] = k, n
    S_e, A_e = s.sum(0), a.sum(0)
    if np.any(A_e <= 0):
        return None
    T = float((S_e / A_e).mean())
    # Delete-one-trial jackknife pseudo-values N T − (N − 1) T_(−i): for TSR (a mean) exactly the
    # trial's mean over the exposures; for GSR (a ratio) they give the ratio's jackknife variance,
    # which covers better at 20 trials than the first-order linearisation. Where a trial holds
    # every attempt of an exposure, leaving it out leaves no rate: its linearised term stands in.
    left = A_e[None, :] - a
    safe = np.where(left > 0, left, 1.0)
    R = S_e / A_e
    R_without = np.where(left > 0, (S_e[None, :] - s) / safe, R[None, :] - (s - R * a) / A_e)
    pseudo = N * T - (N - 1) * R_without.mean(1)
    return T, {i: float(pseudo[index[i]]) for i in trials}, float(a.sum())


@dataclass(frozen=True)
class Estimate:
    """A rate pooled over exposures and training seeds, with its variance split into the
    trials' part and the seeds' part (see the module)."""

    value: float
    var_trial: float
    var_seed: float
    # the mean squares behind the variance, (c · MS, degrees of freedom), for Satterthwaite
    variance_terms: tuple[tuple[float, float], ...]
    trials: int  # trials common to every seed
    seeds: int
    attempts: float  # episodes (TSR) or grasp attempts (GSR) behind it, every seed
    trial_values: dict[int, float]  # trial -> its pseudo-value averaged over seeds (for pairing)
    seed_trial_values: dict[int, dict[int, float]]  # training seed -> trial -> its pseudo-value

    @property
    def variance(self) -> float:
        return self.var_trial + self.var_seed

    @property
    def undefined(self) -> str | None:
        """Why the estimate has no interval (`srg.undefined`), or None: one trial of one seed leaves
        nothing to estimate the variance from (its ten exposures share the one scene)."""
        return ONE_TRIAL if self.trials < 2 and self.seeds < 2 else None

    @property
    def df(self) -> float:
        """Welch–Satterthwaite degrees of freedom of the mean squares the variance is made of."""
        return _satterthwaite(self.variance_terms)

    @property
    def n_eff(self) -> float:
        """The sample size at which a binomial rate would have this variance (at most the
        attempts behind it)."""
        p, v = self.value, self.variance
        if v <= 1e-15 or p <= 0 or p >= 1:
            return self.attempts
        return min(self.attempts, p * (1 - p) / v)

    @property
    def interval(self) -> tuple[float, float]:
        if self.undefined:
            return math.nan, math.nan
        return wilson(self.value * self.n_eff, self.n_eff, float(stats.t.ppf(0.975, self.df)))


def _satterthwaite(terms) -> float:
    """Degrees of freedom of Σ c_k MS_k: (Σ c_k MS_k)² / Σ (c_k MS_k)² / df_k, and no fewer than
    the fewest of its positive terms'. With a negative term (the seed part's − MS_residual) the
    formula alone can fall far below that when the seed part is barely positive, and Student's t
    at a fraction of a degree of freedom makes an interval thousands of times wider than any rate."""
    terms = [(v, df) for v, df in terms if df > 0]
    total = sum(v for v, _ in terms)
    squares = sum(v * v / df for v, df in terms)
    if total <= 0 or squares <= 0:
        return float(max([df for _, df in terms], default=1.0))
    return max(total * total / squares, float(min(df for v, df in terms if v > 0)))


def _seed_part(Y: np.ndarray) -> tuple[float, list[tuple[float, float]]]:
    """The seed part of the variance of the mean of Y (seeds x trials of pseudo-values) by the
    two-way analysis of variance of the module's docstring, and its (c · MS, df) terms; zero
    when the seeds spread no more than the trials' noise explains."""
    S, N = Y.shape
    if S < 2 or N < 2:
        return 0.0, []
    seed_means, trial_means = Y.mean(1), Y.mean(0)
    ms_seed = N * float(((seed_means - Y.mean()) ** 2).sum()) / (S - 1)
    resid = Y - seed_means[:, None] - trial_means[None, :] + Y.mean()
    ms_resid = float((resid ** 2).sum()) / ((S - 1) * (N - 1))
    if ms_seed <= ms_resid:
        return 0.0, []
    return (ms_seed - ms_resid) / (S * N), [(ms_seed / (S * N), S - 1), (-ms_resid / (S * N), (S - 1) * (N - 1))]


def estimate(by_seed: dict[int, Cells], exposures) -> Estimate | None:
    """The mean over `exposures` of a model's per-exposure rates, averaged over its training
    seeds, with its variance (trial and seed parts); None when a seed lacks an exposure."""
    exposures = [float(e) for e in exposures]
    per_seed = {seed: _seed_pseudo_values(cells, exposures) for seed, cells in sorted(by_seed.items())}
    if not per_seed or any(v is None for v in per_seed.values()):
        return None
    common = sorted(set.intersection(*(set(v[1]) for v in per_seed.values())))
    S, N = len(per_seed), len(common)
    if N == 0:
        return None
    Y = np.array([[v[1][i] for i in common] for v in per_seed.values()])  # S x N pseudo-values
    value = float(np.mean([v[0] for v in per_seed.values()]))
    trial_means = Y.mean(0)
    var_trial = float(((trial_means - trial_means.mean()) ** 2).sum() / (N * (N - 1))) if N > 1 else 0.0
    terms = [(var_trial, N - 1)]
    var_seed, seed_terms = _seed_part(Y)
    terms += seed_terms
    if S > 1 and N == 1:  # one trial each: the seeds' spread is all there is
        var_seed = float(np.var([v[0] for v in per_seed.values()], ddof=1)) / S
        terms = [(var_seed, S - 1)]
    return Estimate(value, var_trial, var_seed, tuple(terms), N, S, sum(v[2] for v in per_seed.values()),
                    dict(zip(common, trial_means.tolist())),
                    {seed: dict(zip(common, row.tolist())) for seed, row in zip(per_seed, Y)})


def paired_difference(a: Estimate, b: Estimate, same_models: bool = False) -> tuple[float, float, float]:
    """a − b and its 95% interval: MOVER on the two Wilson intervals, with the correlation the two
    estimates share. For two models (two variants: independent trainings) that is the trials'.
    With `same_models` (a and b the same training seeds' checkpoints, evaluated twice: a drop
    across simulators) it is the correlation that the variance of a − b, its pseudo-values
    differenced trial by trial and seed by seed (`paired_contrast`), implies, and Wilson's
    quantile is Student's t at the fewest degrees of freedom of a, b and that variance: a seed
    part resting on S − 1 degrees of freedom must not borrow the trials' N − 1."""
    d = a.value - b.value
    if a.undefined or b.undefined:
        return d, math.nan, math.nan
    if same_models:
        if set(a.seed_trial_values) != set(b.seed_trial_values):
            raise ValueError(f"same_models: the training seeds differ ({sorted(a.seed_trial_values)} against "
                             f"{sorted(b.seed_trial_values)})")
        variance, terms = _contrast_variance([a, b], [1, -1])
        if variance is None:
            return d, math.nan, math.nan
        rho = 0.0
        if a.variance > 0 and b.variance > 0:
            rho = (a.variance + b.variance - variance) / (2 * math.sqrt(a.variance * b.variance))
        t = float(stats.t.ppf(0.975, min(a.df, b.df, _satterthwaite(terms))))
        (l1, u1) = wilson(a.value * a.n_eff, a.n_eff, t)
        (l2, u2) = wilson(b.value * b.n_eff, b.n_eff, t)
    else:
        common = sorted(set(a.trial_values) & set(b.trial_values))
        rho = 0.0
        if len(common) > 1 and a.variance > 0 and b.variance > 0:
            x = np.array([a.trial_values[i] for i in common])
            y = np.array([b.trial_values[i] for i in common])
            cov = float(((x - x.mean()) * (y - y.mean())).sum()) / (len(common) * (len(common) - 1))
            rho = cov / math.sqrt(a.variance * b.variance)
        (l1, u1), (l2, u2) = a.interval, b.interval
    rho = max(-1.0, min(1.0, rho))
    p1, p2 = a.value, b.value
    lo = d - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * rho * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    hi = d + math.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * rho * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2))
    return d, lo, hi


def _contrast_variance(estimates: list[Estimate], weights: list[float]) -> tuple[float | None, list]:
    """The variance of Σ w_i · estimate_i for rates measured on the same trials, and its
    (c · MS, df) terms; None when fewer than two trials are common to all.

    The trials' part: the per-trial pseudo-values combined trial by trial, so every correlation
    the shared trials carry is kept, and their spread over the trials (s² / N). The seeds' part:
    estimates of the same training seeds (one model's checkpoints evaluated in two simulators)
    are combined seed by seed, so that a seed that drops more than its siblings counts once, and
    the spread between the combined seeds beyond the trials' noise is added (the two-way
    analysis of `estimate`). Estimates with the same seed numbers but different trainings pair
    their seeds arbitrarily, which leaves that spread's expectation unchanged (independent
    trainings)."""
    common = sorted(set.intersection(*(set(e.trial_values) for e in estimates)))
    N = len(common)
    if N < 2:
        return None, []
    y = np.array([sum(w * e.trial_values[i] for w, e in zip(weights, estimates)) for i in common])
    variance = float(y.var(ddof=1)) / N
    terms = [(variance, N - 1)]
    by_seeds: dict[tuple[int, ...], list[tuple[float, Estimate]]] = defaultdict(list)
    for w, e in zip(weights, estimates):
        by_seeds[tuple(sorted(e.seed_trial_values))].append((w, e))
    for seeds, members in by_seeds.items():
        Y = np.array([[sum(w * e.seed_trial_values[s][i] for w, e in members) for i in common] for s in seeds])
        var_seed, seed_terms = _seed_part(Y)
        variance += var_seed
        terms += seed_terms
    return variance, terms


def paired_contrast(estimates: list[Estimate], weights: list[float]) -> tuple[float, float, float]:
    """Σ w_i · estimate_i and its 95% interval, for rates measured on the same trials (a
    difference of differences: how much more one model drops than another), with the variance
    of `_contrast_variance` and Student's t at its Welch–Satterthwaite degrees of freedom; no
    interval (nan) under two shared trials."""
    value = float(sum(w * e.value for w, e in zip(weights, estimates)))
    variance, terms = _contrast_variance(estimates, weights)
    if variance is None:
        return value, math.nan, math.nan
    half = float(stats.t.ppf(0.975, _satterthwaite(terms))) * math.sqrt(variance)
    return value, value - half, value + half


# ------------------------------------------------- agreement of two sets of rates (orderings)

BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0  # a report is the same every time it is written


def pearson(x, y) -> float:
    """Pearson r; nan where it says nothing: under three points (two always correlate ±1) or a
    flat set of rates."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 3 or x.std() == 0 or y.std() == 0:
        return math.nan
    return float(np.corrcoef(x, y)[0, 1])


def mmrv(reference, other) -> float:
    """Mean maximum rank violation (SimplerEnv): over variants i, the largest |R_i − R_j| of the
    reference rates over the variants j whose order the other rates flip."""
    r, o = np.asarray(reference, float), np.asarray(other, float)
    n = len(r)
    if n < 2:
        return math.nan
    worst = [max((abs(r[i] - r[j]) for j in range(n) if (r[i] < r[j]) != (o[i] < o[j])), default=0.0)
             for i in range(n)]
    return float(np.mean(worst))


# The r of a shape or an ordering is taken between rates that are each a mean of N trials, and
# the trials' noise (a TSR of 20 trials has σ up to 0.11) spreads the points the way a real
# difference between them would, with nothing shared between the two sets: it pulls r toward 0.
# Where a curve's true spread across the exposures is small next to that noise, as for most of
# this harness's curves, the observed r of two curves of exactly the same shape is far below 1,
# and a bootstrap of it, which adds the noise again, lies lower still: where the true curves
# vary, its 95% interval covers the true r in 0% to 77% of synthetic sweeps
# (results/checks/r_coverage.json). The r this module reports is corrected for that attenuation
# (Spearman's correction): each spread and the covariance less the part the trials' noise alone
# contributes, estimated from the same trials. Its percentile interval covers 91-96% in those
# designs (78% where the curve barely rises above its noise). A resample's own truth is the
# observed, noisy curve, so the interval can lie below the corrected r.


def _blocks(rates) -> list[np.ndarray]:
    """A (points, trials) array of per-trial outcomes, or a list of such blocks of separate
    trials (one per task), as float arrays."""
    return [np.asarray(b, float) for b in (rates if isinstance(rates, (list, tuple)) else [rates])]


def _spread(xs: list[np.ndarray], ys: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The covariance over the points of two sets of trial means (the population form, as a set
    of rates is all the points there are), and its expectation under the trials' noise alone.
    Blocks are (..., points, trials), paired block by block (the same trials); the noise of the
    means has covariance Σ = C / N (C the trials' covariance), and the noise's covariance over
    P points has expectation (tr Σ − 1ᵀΣ1 / P) / P."""
    mx = np.concatenate([b.mean(-1) for b in xs], -1)
    my = np.concatenate([b.mean(-1) for b in ys], -1)
    points = mx.shape[-1]
    s = ((mx - mx.mean(-1, keepdims=True)) * (my - my.mean(-1, keepdims=True))).mean(-1)
    trace, total = 0.0, 0.0
    for bx, by in zip(xs, ys):
        n = bx.shape[-1]
        dx, dy = bx - bx.mean(-1, keepdims=True), by - by.mean(-1, keepdims=True)
        trace = trace + (dx * dy).sum((-2, -1)) / (n - 1) / n
        total = total + (dx.sum(-2) * dy.sum(-2)).sum(-1) / (n - 1) / n
    return s, (trace - total / points) / points


def _corrected_r(xs, ys, fixed, at_limit: bool, clip: bool = True):
    """The noise-corrected r of `xs` with the paired blocks `ys` or with a `fixed` set of rates.
    Where a corrected spread is not positive the points are flat within their noise and there is
    no r: nan, or with `at_limit` (a bootstrap resample) the sign of the corrected covariance,
    the value r tends to as that spread falls to 0, so such resamples widen the interval to a
    bound, as a curve no different from flat should. The correction can overshoot ±1 (each
    spread less its noise estimate is itself noisy); it is clipped there unless `clip` is off."""
    sxx, nxx = _spread(xs, xs)
    if fixed is None:
        syy, nyy = _spread(ys, ys)
        sxy, nxy = _spread(xs, ys)
    else:
        f = fixed - fixed.mean()
        mx = np.concatenate([b.mean(-1) for b in xs], -1)
        syy, nyy = float((f * f).mean()), 0.0
        sxy, nxy = ((mx - mx.mean(-1, keepdims=True)) * f).mean(-1), 0.0
    vx, vy, c = sxx - nxx, syy - nyy, sxy - nxy
    ok = (vx > 0) & (vy > 0)
    r = c / np.sqrt(np.where(ok, vx * vy, 1.0))
    return np.where(ok, np.clip(r, -1.0, 1.0) if clip else r, np.sign(c) if at_limit else np.nan)


def pearson_agreement(x, y) -> dict:
    """How far two sets of rates agree: `x` a (points, trials) array of per-trial outcomes (or a
    list of such blocks, each of its own trials), `y` either blocks of the same shapes and trials
    (paired: the same scenes in the other simulator) or a fixed set of rates, one per point (the
    paper's). Gives the observed Pearson r of the trial means, the noise-corrected r (the r of
    the true rates, estimated), whether that estimate went past ±1 and was clipped there, and
    its 95% percentile bootstrap interval over the trials, each block's trials resampled on their
    own; nan and no interval where an r is undefined (under three points, or points flat within
    their noise)."""
    xs = _blocks(x)
    paired = any(np.ndim(b) == 2 for b in (y if isinstance(y, (list, tuple)) else [y]))
    ys = _blocks(y) if paired else None
    fixed = None if paired else np.asarray(y, float)
    if any(b.ndim != 2 for b in xs):
        raise ValueError(f"per-trial outcomes must be (points, trials) arrays, got shapes {[b.shape for b in xs]}")
    if paired and [b.shape for b in xs] != [b.shape for b in ys]:
        raise ValueError("paired outcomes must have the same shapes: "
                         f"{[b.shape for b in xs]} and {[b.shape for b in ys]}")
    mx = np.concatenate([b.mean(-1) for b in xs])
    if not paired and fixed.shape != mx.shape:
        raise ValueError(f"a fixed set of rates needs one rate per point: {fixed.shape} for {len(mx)} points")
    observed = pearson(mx, np.concatenate([b.mean(-1) for b in ys]) if paired else fixed)
    nan = {"pearson_r": round(observed, 3), "pearson_r_corrected": math.nan, "pearson_r_corrected_clipped": False,
           "pearson_r_corrected_ci": [math.nan, math.nan]}
    if len(mx) < 3:
        return {**nan, "undefined": FEW_POINTS}
    if any(b.shape[-1] < 2 for b in xs):
        return {**nan, "undefined": FLAT_RATES if math.isnan(observed) else ONE_TRIAL_BOOTSTRAP}
    unclipped = float(_corrected_r(xs, ys, fixed, at_limit=False, clip=False))
    if math.isnan(unclipped):
        return {**nan, "undefined": FLAT_RATES}
    corrected = max(-1.0, min(1.0, unclipped))

    def statistic(*indices, axis=-1):
        take = lambda blocks: [np.moveaxis(b[:, i], 0, -2) for b, i in zip(blocks, indices)]
        return _corrected_r(take(xs), take(ys) if paired else None, fixed, at_limit=True)

    res = stats.bootstrap(tuple(np.arange(b.shape[-1]) for b in xs), statistic, vectorized=True, paired=False,
                          n_resamples=BOOTSTRAP_RESAMPLES, method="percentile",
                          rng=np.random.default_rng(BOOTSTRAP_SEED))
    ci = [round(float(res.confidence_interval.low), 3), round(float(res.confidence_interval.high), 3)]
    return {"pearson_r": round(observed, 3), "pearson_r_corrected": round(corrected, 3),
            "pearson_r_corrected_clipped": abs(unclipped) > 1.0 + 1e-9, "pearson_r_corrected_ci": ci,
            "undefined": None}


def peak_support(rates, peaks: list[int]) -> float:
    """How firmly a curve peaks where it does: of BOOTSTRAP_RESAMPLES resamples of the trials
    (`rates` is exposures x trials of per-trial outcomes), the share whose curve has its maximum
    (or one of its tied maxima) at one of `peaks` (indices into the exposures). Near 1: the peak
    stands out of the trials' noise; near 1 / exposures: any exposure could have come out top.
    nan for one trial: there is nothing to resample (`srg.undefined.ONE_TRIAL_BOOTSTRAP`)."""
    rates = np.asarray(rates, float)
    peaks = list(peaks)
    if rates.ndim != 2 or not peaks or not all(0 <= i < len(rates) for i in peaks):
        raise ValueError(f"a peak's support needs exposures x trials outcomes and peaks among the exposures, "
                         f"got shape {rates.shape} and peaks {peaks}")
    if rates.shape[1] < 2:
        return math.nan

    def peaks_there(indices, axis=-1):  # 1.0 for each resample whose curve tops out at one of `peaks`
        curves = rates[:, indices].mean(-1)  # exposures x resamples
        top = np.isclose(curves, curves.max(0, keepdims=True), rtol=0, atol=1e-9)
        return top[peaks].any(0).astype(float)

    # The trials share their scenes across exposures, so a resample draws whole trials (columns).
    res = stats.bootstrap((np.arange(rates.shape[1]),), peaks_there, vectorized=True, n_resamples=BOOTSTRAP_RESAMPLES,
                          method="percentile", rng=np.random.default_rng(BOOTSTRAP_SEED))
    return float(res.bootstrap_distribution.mean())


def bootstrap_interval(statistic, samples: tuple) -> list[float]:
    """95% percentile bootstrap interval of `statistic(*resampled)`, each of `samples` (the trial
    indices of one task) resampled on its own; [nan, nan] when a sample has fewer than two
    members (`srg.undefined.ONE_TRIAL_BOOTSTRAP`). The statistic must not return nan (a resample
    with a flat set of rates has no Pearson r: count it as 0)."""
    if not samples or any(len(s) < 2 for s in samples):
        return [math.nan, math.nan]
    res = stats.bootstrap(samples, statistic, vectorized=False, paired=False, n_resamples=BOOTSTRAP_RESAMPLES,
                          method="percentile", rng=np.random.default_rng(BOOTSTRAP_SEED))
    return [round(float(res.confidence_interval.low), 3), round(float(res.confidence_interval.high), 3)]
