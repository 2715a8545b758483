"""The study's analysis: task performance, Table 2/3 summaries, slopes, ANOVAs, power.

Everything here reads :class:`~usarteam.experiments.records.TrialRecord` lines (simulated
sweeps and human studies alike) and computes, with pandas, statsmodels and pingouin:

* task performance TP (paper eqs. 14-17), normalised over the experiment's trials;
* Table 2 (mean and range per mode x team size) and Table 3 (coverage per mode x team size);
* exploration time against team size: a 2nd-order least-squares fit per mode (Fig. 7) and the
  linear slope in s/robot with its confidence interval (statsmodels OLS);
* a two-way between-trials ANOVA per metric (mode x team size; the paper's F(1, 160) design),
  a repeated-measures ANOVA with participants as subjects (Greenhouse-Geisser correction), and
  a power analysis (achieved power, participants needed for 0.8 power).

The formulas and their choices are in ``docs/experiments.md``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from usarteam.experiments.records import RecordError, TrialRecord

METRICS: dict[str, str] = {
    "coverage_pct": "% of scene explored",
    "victims_found_pct": "% of victims found",
    "collisions": "# of collisions",
    "exploration_time_s": "total exploration time (s)",
    "interaction_effort": "interaction effort IE",
    "task_performance": "task performance TP",
    "false_tags": "# of false tags",
}
"""The metrics the analysis reports, with their labels."""

ANOVA_METRICS = (
    "coverage_pct",
    "victims_found_pct",
    "exploration_time_s",
    "collisions",
    "interaction_effort",
    "task_performance",
)
"""The metrics the paper tests with an ANOVA (section 5.2), in its order."""

MAX_RECORD_LINE_BYTES = 1 << 20
"""A results line longer than this is refused (a record is a few hundred bytes)."""


class AnalysisError(ValueError):
    """Results that cannot be analysed (the message says which file or what is missing)."""


# ---------------------------------------------------------------------------- loading


def load_records(path: str | Path) -> list[TrialRecord]:
    """Every trial record of a results folder (``*.jsonl`` in it and in ``results/``) or file.

    A truncated last line (a sweep killed while writing) is skipped; any other bad line is
    an error naming the file and line.

    Raises:
        AnalysisError: No such folder, no results in it, or a bad line.
    """
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob("*.jsonl")) + sorted((p / "results").glob("*.jsonl"))
    elif p.is_file():
        files = [p]
    else:
        raise AnalysisError(f"{p}: no such results folder or file")
    if not files:
        raise AnalysisError(f"{p}: no *.jsonl results in it (nor in {p / 'results'})")
    records: list[TrialRecord] = []
    for f in files:
        try:
            raw = f.read_bytes()
        except OSError as exc:
            raise AnalysisError(f"{f}: cannot read ({exc.strerror})") from None
        lines = raw.split(b"\n")
        for i, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            last = i == len(lines) and not raw.endswith(b"\n")
            if len(line) > MAX_RECORD_LINE_BYTES:
                raise AnalysisError(f"{f}:{i}: line of {len(line)} bytes is not a trial record")
            try:
                records.append(
                    TrialRecord.from_json_line(line.decode("utf-8"), where=f"{f.name}:{i}")
                )
            except UnicodeDecodeError:
                raise AnalysisError(f"{f}:{i}: not UTF-8 text") from None
            except RecordError as exc:
                if last:
                    continue  # a trial cut off while it was written: the sweep redoes it
                raise AnalysisError(str(exc)) from None
    if not records:
        raise AnalysisError(f"{p}: the results files hold no trial record")
    return records


def records_frame(records: Iterable[TrialRecord]) -> pd.DataFrame:
    """One row per trial: the record's keys and its metrics as columns."""
    rows = []
    for r in records:
        m = r.metrics
        row = {
            "experiment": r.experiment,
            "key": r.key,
            "source": r.source,
            "participant": r.participant,
            "mode": r.mode,
            "robots": int(r.robots),
            "scene": r.scene,
            "scene_seed": r.scene_seed,
            "seed": r.seed,
            "order": r.order,
        }
        for name in (
            "coverage_pct",
            "victims_found_pct",
            "victims_total",
            "false_tags",
            "collisions",
            "exploration_time_s",
            "operator_control_time_s",
            "interaction_effort",
            "help_queue_mean",
            "help_queue_max",
            "help_wait_mean_s",
        ):
            v = m.get(name)
            row[name] = (
                float(v) if isinstance(v, int | float) and not isinstance(v, bool) else np.nan
            )
        hr = m.get("help_requests")
        row["help_requests_total"] = (
            float(sum(v for v in hr.values() if isinstance(v, int | float)))
            if isinstance(hr, dict)
            else np.nan
        )
        rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- task performance


@dataclass(frozen=True)
class TPConfig:
    """Task performance, paper eqs. 14-17."""

    weights: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)
    """``(w1, w2, w3)`` for scene explored, collisions and victims found; they must sum to 1
    (the paper's constraint); equal by default (the paper does not give its weights)."""
    collision_offset: float = 1.0
    """Added to each trial's collision count before eq. 16. Eq. 16 divides by the collision
    rate, which is infinite for a trial without collisions (most semi-autonomous ones); one
    added collision keeps every trial finite and the order of trials unchanged."""

    def __post_init__(self) -> None:
        w = self.weights
        if len(w) != 3 or any(not math.isfinite(x) or x < 0 for x in w):
            raise ValueError(f"TP weights must be three non-negative numbers, actual value: {w}")
        if abs(sum(w) - 1.0) > 1e-6:
            raise ValueError(f"TP weights must sum to 1 (paper eq. 14), actual sum: {sum(w):g}")
        if not (math.isfinite(self.collision_offset) and self.collision_offset > 0):
            raise ValueError(
                f"collision_offset must be a positive number, actual value: {self.collision_offset}"
            )


def task_performance(
    coverage_pct: Sequence[float],
    collisions: Sequence[float],
    victims_pct: Sequence[float],
    exploration_time_s: Sequence[float],
    config: TPConfig = TPConfig(),
) -> np.ndarray:
    """TP of each trial of one experiment (paper eqs. 14-17).

    Per trial ``h``, the rates over its exploration time ``E_h`` are ``S_t = S / E_h``,
    ``C_t = (C + offset) / E_h`` and ``V_t = V / E_h``; normalised over the experiment's
    trials, ``S_h = S_t / max S_t``, ``C_h = (max C_t / C_t) / max(max C_t / C_t)`` and
    ``V_h = V_t / max V_t``; ``TP_h = w1 S_h + w2 C_h + w3 V_h``, in ``[0, 1]``.

    Raises:
        ValueError: Arrays of different lengths, or a non-positive exploration time.
    """
    S = np.asarray(coverage_pct, dtype=float)
    C = np.asarray(collisions, dtype=float) + config.collision_offset
    V = np.asarray(victims_pct, dtype=float)
    E = np.asarray(exploration_time_s, dtype=float)
    if not (S.shape == C.shape == V.shape == E.shape) or S.ndim != 1:
        raise ValueError("task_performance needs four 1-D arrays of the same length")
    if S.size == 0:
        return np.zeros(0)
    if (E <= 0).any() or not np.isfinite(E).all():
        raise ValueError(
            f"exploration times must be positive, actual minimum: {float(np.nanmin(E))!r}"
        )
    St, Ct, Vt = S / E, C / E, V / E

    def norm(x: np.ndarray) -> np.ndarray:
        top = x.max()
        return x / top if top > 0 else np.zeros_like(x)

    w1, w2, w3 = config.weights
    return w1 * norm(St) + w2 * norm(Ct.max() / Ct) + w3 * norm(Vt)


def add_task_performance(df: pd.DataFrame, config: TPConfig = TPConfig()) -> pd.DataFrame:
    """A copy of ``df`` with a ``task_performance`` column, normalised per experiment."""
    out = df.copy()
    out["task_performance"] = np.nan
    for _, idx in out.groupby("experiment").groups.items():
        g = out.loc[idx]
        out.loc[idx, "task_performance"] = task_performance(
            g["coverage_pct"],
            g["collisions"],
            g["victims_found_pct"],
            g["exploration_time_s"],
            config,
        )
    return out


# ---------------------------------------------------------------------------- tables


def summary_table(df: pd.DataFrame, metrics: Sequence[str]) -> pd.DataFrame:
    """Mean, min and max of each metric per mode x team size (Table 2's layout)."""
    cols = [m for m in metrics if m in df.columns]
    g = df.groupby(["mode", "robots"])[cols]
    mean, lo, hi = g.mean(), g.min(), g.max()
    n = df.groupby(["mode", "robots"]).size().rename("trials")
    parts = [n]
    for m in cols:
        parts += [mean[m].rename(f"{m}_mean"), lo[m].rename(f"{m}_min"), hi[m].rename(f"{m}_max")]
    return pd.concat(parts, axis=1).reset_index()


@dataclass(frozen=True)
class SlopeFit:
    """Exploration time against team size for one mode."""

    mode: str
    slope_s_per_robot: float
    """Linear least-squares slope over every trial (s/robot)."""
    slope_ci95: tuple[float, float]
    intercept_s: float
    quadratic: tuple[float, float, float]
    """2nd-order least-squares fit of the per-size means, ``(a, b, c)`` of ``a n^2 + b n + c``."""
    r2_linear: float


def time_fits(df: pd.DataFrame) -> list[SlopeFit]:
    """Linear (all trials, statsmodels OLS) and 2nd-order (per-size means) fits per mode."""
    import statsmodels.api as sm

    fits = []
    for mode, g in df.groupby("mode"):
        sizes = np.sort(g["robots"].unique())
        if sizes.size < 2:
            continue
        X = sm.add_constant(g["robots"].to_numpy(dtype=float))
        res = sm.OLS(g["exploration_time_s"].to_numpy(dtype=float), X).fit()
        ci = res.conf_int(0.05)[1]
        means = g.groupby("robots")["exploration_time_s"].mean()
        deg = 2 if sizes.size >= 3 else 1
        poly = np.polynomial.Polynomial.fit(means.index.to_numpy(float), means.to_numpy(), deg)
        coef = poly.convert().coef.tolist() + [0.0] * (3 - deg - 1)
        c0, c1, c2 = coef[0], coef[1], coef[2]
        fits.append(
            SlopeFit(
                mode=str(mode),
                slope_s_per_robot=float(res.params[1]),
                slope_ci95=(float(ci[0]), float(ci[1])),
                intercept_s=float(res.params[0]),
                quadratic=(float(c2), float(c1), float(c0)),
                r2_linear=float(res.rsquared),
            )
        )
    return fits


# ---------------------------------------------------------------------------- ANOVAs and power


@dataclass(frozen=True)
class AnovaRow:
    """One effect of one ANOVA."""

    metric: str
    effect: str
    """``"mode"``, ``"robots"`` or ``"mode * robots"``."""
    df1: float
    df2: float
    f_value: float
    p: float
    effect_size: float
    """Partial eta squared (two-way ANOVA) or generalised eta squared (repeated measures)."""
    p_corrected: float | None = None
    """Greenhouse-Geisser corrected p (repeated measures, where sphericity matters)."""
    epsilon: float | None = None
    """Greenhouse-Geisser epsilon (repeated measures)."""


def _finite(x: object) -> float:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return float("nan")
    return v


def two_way_anova(df: pd.DataFrame, metrics: Sequence[str] = ANOVA_METRICS) -> list[AnovaRow]:
    """Mode x team size between-trials ANOVA (type II sums of squares) per metric.

    With 21 participants x 2 modes x 4 sizes, the error has 168 - 8 = 160 degrees of freedom:
    the paper's F(1, 160) for the mode effect. A metric that does not vary at all is skipped.
    """
    import pingouin as pg

    rows = []
    d = df.copy()
    d["robots"] = d["robots"].astype(str)
    for metric in metrics:
        if metric not in d.columns or d[metric].isna().all():
            continue
        sub = d[["mode", "robots", metric]].dropna()
        if sub["mode"].nunique() < 2 or sub[metric].nunique() < 2:
            continue
        factors = ["mode", "robots"] if sub["robots"].nunique() > 1 else ["mode"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            aov = pg.anova(data=sub, dv=metric, between=factors, ss_type=2, effsize="np2")
        if "DF" not in aov.columns:  # one factor: pingouin's one-way table (ddof1, ddof2)
            r = aov.iloc[0]
            if float(r["ddof2"]) > 0 and "F" in aov.columns:
                rows.append(
                    AnovaRow(
                        metric=metric,
                        effect=str(r["Source"]),
                        df1=float(r["ddof1"]),
                        df2=float(r["ddof2"]),
                        f_value=_finite(r["F"]),
                        p=_finite(r["p_unc"] if "p_unc" in r else r["p-unc"]),
                        effect_size=_finite(r["np2"]),
                    )
                )
            continue
        resid = aov[aov["Source"] == "Residual"]
        df2 = float(resid["DF"].iloc[0])
        for _, r in aov.iterrows():
            src = str(r["Source"])
            if src == "Residual":
                continue
            rows.append(
                AnovaRow(
                    metric=metric,
                    effect=src.replace(" * ", " * "),
                    df1=float(r["DF"]),
                    df2=df2,
                    f_value=_finite(r["F"]),
                    p=_finite(r["p_unc"] if "p_unc" in r else r["p-unc"]),
                    effect_size=_finite(r["np2"]),
                )
            )
    return rows


def repeated_measures_anova(
    df: pd.DataFrame, metrics: Sequence[str] = ANOVA_METRICS
) -> list[AnovaRow]:
    """Mode x team size within-participant ANOVA (participants as subjects), per metric.

    Only participants with every mode x size cell are used. Greenhouse-Geisser corrected p
    values are given for the effects with more than two levels.
    """
    import pingouin as pg

    d = df.dropna(subset=["participant"]).copy()
    if d.empty:
        return []
    cells = d.groupby("participant")[["mode", "robots"]].apply(
        lambda g: len(set(zip(g["mode"], g["robots"], strict=True)))
    )
    full = d["mode"].nunique() * d["robots"].nunique()
    keep = cells[cells == full].index
    d = d[d["participant"].isin(keep)]
    if d["participant"].nunique() < 3 or d["mode"].nunique() < 2:
        return []
    rows = []
    within = ["mode", "robots"] if d["robots"].nunique() > 1 else ["mode"]
    for metric in metrics:
        if metric not in d.columns:
            continue
        sub = (
            d[["participant", "mode", "robots", metric]]
            .dropna()
            .groupby(["participant", "mode", "robots"], as_index=False)[metric]
            .mean()
        )
        if sub[metric].nunique() < 2:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                aov = pg.rm_anova(
                    data=sub,
                    dv=metric,
                    within=within if len(within) > 1 else within[0],
                    subject="participant",
                    correction=True,
                    detailed=True,
                )
            except (ValueError, ZeroDivisionError, np.linalg.LinAlgError):
                continue
        err = aov[aov["Source"].isin(["Error", "Residual"])]
        df_error = float(err["DF"].iloc[0]) if len(err) else float("nan")
        for _, r in aov.iterrows():
            src = str(r["Source"])
            if src in ("Error", "Residual"):
                continue
            p_gg = r.get("p_GG_corr", r.get("p-GG-corr"))
            eps = r.get("eps")
            rows.append(
                AnovaRow(
                    metric=metric,
                    effect=src,
                    df1=_finite(r.get("ddof1", r.get("DF"))),
                    df2=_finite(r["ddof2"]) if "ddof2" in r else df_error,
                    f_value=_finite(r["F"]),
                    p=_finite(r.get("p_unc", r.get("p-unc"))),
                    effect_size=_finite(r.get("ng2", r.get("np2"))),
                    p_corrected=None if p_gg is None else _finite(p_gg),
                    epsilon=None if eps is None else _finite(eps),
                )
            )
    return rows


@dataclass(frozen=True)
class PowerRow:
    """Power of the mode comparison for one metric (paired, one-tailed, as the paper)."""

    metric: str
    participants: int
    effect_size_dz: float
    """Cohen's d_z of the per-participant difference semi - teleop (mean over team sizes)."""
    achieved_power: float
    """Power of a one-tailed paired t-test at alpha 0.05 with this many participants."""
    participants_for_80pct: int | None
    """Participants needed for 0.8 power (``None``: no difference to detect)."""


def _paired_power(analysis: Any, dz: float, n: int, alpha: float) -> float:
    """One-tailed power of a paired t-test with effect ``dz`` and ``n`` pairs.

    statsmodels computes it as ``1 - cdf`` of the noncentral t, which scipy returns as NaN for
    some large noncentralities (d_z 8.95 with 21 pairs); the survival function gives the same
    quantity without that cancellation, so it is used when statsmodels gives NaN.
    """
    power = float(analysis.power(effect_size=dz, nobs=n, alpha=alpha, alternative="larger"))
    if math.isnan(power):
        from scipy import stats

        df = n - 1
        power = float(stats.nct.sf(stats.t.isf(alpha, df), df, dz * math.sqrt(n)))
    return power


def power_analysis(
    df: pd.DataFrame,
    metrics: Sequence[str] = ANOVA_METRICS,
    *,
    modes: tuple[str, str] = ("semi", "teleop"),
    alpha: float = 0.05,
) -> list[PowerRow]:
    """One-tailed paired power analysis of the mode effect per metric (statsmodels)."""
    from statsmodels.stats.power import TTestPower

    d = df.dropna(subset=["participant"])
    d = d[d["mode"].isin(modes)]
    if d["mode"].nunique() < 2:
        return []
    analysis = TTestPower()
    rows = []
    for metric in metrics:
        if metric not in d.columns:
            continue
        per = d.groupby(["participant", "mode"])[metric].mean().unstack("mode").dropna()
        if len(per) < 2 or not set(modes) <= set(per.columns):
            continue
        diff = (per[modes[0]] - per[modes[1]]).to_numpy(dtype=float)
        sd = float(diff.std(ddof=1))
        mean = float(diff.mean())
        if mean == 0.0:
            rows.append(PowerRow(metric, len(per), 0.0, alpha, None))
            continue
        dz = abs(mean) / sd if sd > 0 else float("inf")
        if not math.isfinite(dz):
            rows.append(PowerRow(metric, len(per), dz, 1.0, 2))
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            achieved = _paired_power(analysis, dz, len(per), alpha)
            # The smallest sample with 0.8 power, by the power at each n (statsmodels' root
            # finder fails for the very large effects a simulated study can give).
            needed = next(
                (n for n in range(2, 10_001) if _paired_power(analysis, dz, n, alpha) >= 0.8),
                None,
            )
        rows.append(PowerRow(metric, len(per), dz, achieved, needed))
    return rows
