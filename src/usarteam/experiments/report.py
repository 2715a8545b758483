"""``usarteam report DIR``: every table and figure of the study, beside the paper's numbers.

Reads the trial records of a results folder (simulated sweeps and human studies alike), runs
:mod:`usarteam.experiments.stats`, draws the figures and writes ``DIR/report.md`` and a
self-contained ``DIR/report.html`` (figures embedded), with a "what holds, what differs"
section computed from the data.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from usarteam.experiments import stats
from usarteam.experiments.stats import AnalysisError, TPConfig

# ---------------------------------------------------------------------------- the paper's numbers

PAPER_TABLE2: dict[tuple[str, int], dict[str, tuple[float, float, float]]] = {
    # (mode, robots) -> metric -> (mean, min, max); paper Table 2
    ("semi", 5): {
        "coverage_pct": (100, 100, 100),
        "collisions": (0.3, 0, 7),
        "victims_found_pct": (100, 100, 100),
        "exploration_time_s": (101, 76, 162),
    },
    ("semi", 10): {
        "coverage_pct": (100, 100, 100),
        "collisions": (0.5, 0, 4),
        "victims_found_pct": (100, 100, 100),
        "exploration_time_s": (129, 90, 192),
    },
    ("semi", 15): {
        "coverage_pct": (100, 100, 100),
        "collisions": (6.2, 1, 15),
        "victims_found_pct": (100, 100, 100),
        "exploration_time_s": (184, 109, 344),
    },
    ("semi", 20): {
        "coverage_pct": (100, 100, 100),
        "collisions": (9.5, 0, 27),
        "victims_found_pct": (100, 100, 100),
        "exploration_time_s": (195, 126, 284),
    },
    ("teleop", 5): {
        "coverage_pct": (93, 81, 100),
        "collisions": (10.8, 0, 48),
        "victims_found_pct": (98, 83, 100),
        "exploration_time_s": (319, 168, 811),
    },
    ("teleop", 10): {
        "coverage_pct": (88, 76, 100),
        "collisions": (17.8, 0, 57),
        "victims_found_pct": (98, 90, 100),
        "exploration_time_s": (516, 277, 1082),
    },
    ("teleop", 15): {
        "coverage_pct": (89, 77, 100),
        "collisions": (28.4, 4, 77),
        "victims_found_pct": (98, 93, 100),
        "exploration_time_s": (916, 552, 1688),
    },
    ("teleop", 20): {
        "coverage_pct": (88, 81, 97),
        "collisions": (55.1, 16, 174),
        "victims_found_pct": (97, 92, 100),
        "exploration_time_s": (1405, 737, 3386),
    },
}
PAPER_VICTIMS = {5: 12, 10: 20, 15: 30, 20: 37}
"""Victims in the paper's study scenes (Table 2)."""
PAPER_SLOPES_S_PER_ROBOT = {"semi": 6.7, "teleop": 73.2}
"""Linear least-squares slopes of exploration time against team size (section 5.2)."""
PAPER_MODE_F = {
    "coverage_pct": 279.0,
    "victims_found_pct": 40.42,
    "exploration_time_s": 201.7,
    "collisions": 77.79,
    "interaction_effort": 12740.0,
    "task_performance": 506.2,
}
"""The paper's F(1, 160) of the mode effect per metric (section 5.2), all p < 0.001."""
PAPER_TABLE3 = {
    ("semi", 1): 100,
    ("semi", 4): 100,
    ("direction", 1): 24,
    ("direction", 4): 61,
    ("teleop", 1): 44,
    ("teleop", 4): 93,
}
"""Table 3: % of the 96 m2 highly cluttered scene explored (learning-based = MAXQ ``semi``)."""
PAPER_QUESTIONNAIRE = {
    ("overall_experience", "semi"): 4.1,
    ("overall_experience", "teleop"): 3.1,
    ("felt_stressed", "semi"): 1.9,
    ("felt_stressed", "teleop"): 3.1,
}
"""Section 5.4: the two questionnaire means the text gives (5-point Likert)."""
PAPER_TELEOP_TIME_RATIO_4 = 4.8
"""Section 5.3: with 4 robots, teleoperation took 4.8 times MAXQ's exploration time."""

MODE_LABELS = {
    "semi": "semi-autonomous (MAXQ)",
    "teleop": "teleoperation",
    "auto": "MAXQ, nobody at the console",
    "direction": "direction-based (non-learning)",
    "frontier": "nearest-frontier",
    "coordinated": "coordinated frontier",
}
MODE_COLOURS = {
    "semi": "#1f77b4",
    "teleop": "#d62728",
    "auto": "#17becf",
    "direction": "#8c564b",
    "frontier": "#2ca02c",
    "coordinated": "#9467bd",
}
RATIO_EXPERIMENTS = ("ratio", "study")
"""Experiments with the ratio study's design (simulated ``ratio``, human ``study``)."""


# ---------------------------------------------------------------------------- document model


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass
class Figure:
    path: Path
    caption: str


@dataclass
class Section:
    title: str
    blocks: list[object] = field(default_factory=list)  # str paragraphs, Table, Figure, Section

    def add(self, block: object) -> None:
        self.blocks.append(block)


def _fmt(x: float, nd: int = 1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}f}"


def _p(p: float | None) -> str:
    if p is None or not math.isfinite(p):
        return "-"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _mean_range(mean: float, lo: float, hi: float, nd: int = 1) -> str:
    return f"{_fmt(mean, nd)} ({_fmt(lo, nd)}-{_fmt(hi, nd)})"


# ---------------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
        _plt().close(fig)
    return path


def fig_time_vs_size(df: pd.DataFrame, fits: Sequence[stats.SlopeFit], path: Path) -> Path:
    """Fig. 7: mean exploration time per team size and mode, range bars, 2nd-order fits."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    fit_of = {f.mode: f for f in fits}
    for mode, g in df.groupby("mode"):
        agg = g.groupby("robots")["exploration_time_s"].agg(["mean", "min", "max"])
        x = agg.index.to_numpy(float)
        col = MODE_COLOURS.get(str(mode))
        ax.errorbar(
            x,
            agg["mean"],
            yerr=[agg["mean"] - agg["min"], agg["max"] - agg["mean"]],
            fmt="o",
            color=col,
            capsize=3,
            label=f"{MODE_LABELS.get(str(mode), mode)} (ours)",
        )
        f = fit_of.get(str(mode))
        if f is not None and x.size >= 2:
            xs = np.linspace(x.min(), x.max(), 50)
            a, b, c = f.quadratic
            ax.plot(xs, a * xs**2 + b * xs + c, "-", color=col, lw=1.2)
        paper = [
            (n, PAPER_TABLE2[(str(mode), n)]["exploration_time_s"][0])
            for n in (5, 10, 15, 20)
            if (str(mode), n) in PAPER_TABLE2
        ]
        if paper:
            px, py = zip(*paper, strict=True)
            ax.plot(px, py, "s--", mfc="none", color=col, alpha=0.6, label=f"{mode}: paper")
    ax.set_xlabel("robots on the team")
    ax.set_ylabel("total exploration time (s)")
    ax.set_title("Exploration time vs team size (Fig. 7)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_bars(df: pd.DataFrame, metric: str, title: str, ylabel: str, path: Path) -> Path:
    """Mean (and range) of a metric per team size and mode (Figs. 8 and 9)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    modes = sorted(df["mode"].unique())
    sizes = sorted(df["robots"].unique())
    width = 0.8 / max(1, len(modes))
    for i, mode in enumerate(modes):
        g = df[df["mode"] == mode].groupby("robots")[metric].agg(["mean", "min", "max"])
        g = g.reindex(sizes)
        x = np.arange(len(sizes)) + (i - (len(modes) - 1) / 2) * width
        ax.bar(
            x,
            g["mean"],
            width,
            yerr=[g["mean"] - g["min"], g["max"] - g["mean"]],
            capsize=3,
            color=MODE_COLOURS.get(mode),
            label=MODE_LABELS.get(mode, mode),
        )
    ax.set_xticks(np.arange(len(sizes)), [str(s) for s in sizes])
    ax.set_xlabel("robots on the team")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_scale(df: pd.DataFrame, path: Path) -> Path:
    """Beyond the paper: time, IE and help-request waiting against robots per operator."""
    plt = _plt()
    panels = [
        ("exploration_time_s", "exploration time (s)"),
        ("interaction_effort", "IE"),
        ("help_wait_mean_s", "mean wait for the operator (s)"),
    ]
    panels = [p for p in panels if p[0] in df.columns and df[p[0]].notna().any()]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), squeeze=False)
    for ax, (metric, label) in zip(axes[0], panels, strict=True):
        for mode, g in df.groupby("mode"):
            agg = g.groupby("robots")[metric].mean()
            if agg.notna().any():
                ax.plot(
                    agg.index,
                    agg.to_numpy(),
                    "o-",
                    color=MODE_COLOURS.get(str(mode)),
                    label=MODE_LABELS.get(str(mode), mode),
                )
        ax.set_xlabel("robots per operator")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle("One operator, 5 to 100 robots")
    return _save(fig, path)


def fig_table3(df: pd.DataFrame, path: Path) -> Path:
    """Table 3 as bars: % explored per mode and team size, the paper's values as markers."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    modes = [
        m
        for m in ("semi", "direction", "teleop", "frontier", "coordinated", "auto")
        if m in set(df["mode"])
    ]
    sizes = sorted(df["robots"].unique())
    width = 0.8 / max(1, len(modes))
    for i, mode in enumerate(modes):
        g = df[df["mode"] == mode].groupby("robots")["coverage_pct"].mean().reindex(sizes)
        x = np.arange(len(sizes)) + (i - (len(modes) - 1) / 2) * width
        ax.bar(x, g, width, color=MODE_COLOURS.get(mode), label=MODE_LABELS.get(mode, mode))
        for xi, n in zip(x, sizes, strict=True):
            if (mode, int(n)) in PAPER_TABLE3:
                ax.plot(xi, PAPER_TABLE3[(mode, int(n))], "k_", ms=14, mew=2)
    ax.set_xticks(np.arange(len(sizes)), [f"{s} robot{'s' if s > 1 else ''}" for s in sizes])
    ax.set_ylabel("% of scene explored")
    ax.set_title("Highly cluttered 96 m2 scene (Table 3; black bars: the paper)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)


# ---------------------------------------------------------------------------- sections


def _ratio_section(name: str, df: pd.DataFrame, fig_dir: Path, findings: list[str]) -> Section:
    sec = Section(f"Operator-to-robot ratio study (`{name}`)")
    n_part = df["participant"].nunique()
    sec.add(
        f"{len(df)} trials, {n_part} participants, modes {', '.join(sorted(df['mode'].unique()))}, "
        f"team sizes {', '.join(str(s) for s in sorted(df['robots'].unique()))}."
    )
    # Table 2.
    metrics = [
        "victims_total",
        "coverage_pct",
        "collisions",
        "victims_found_pct",
        "exploration_time_s",
        "false_tags",
        "interaction_effort",
        "task_performance",
    ]
    tab = stats.summary_table(df, metrics)
    rows = []
    for _, r in tab.iterrows():
        key = (str(r["mode"]), int(r["robots"]))
        paper = PAPER_TABLE2.get(key, {})

        def cell(m: str, nd: int = 1, r=r, paper=paper) -> str:
            ours = _mean_range(r[f"{m}_mean"], r[f"{m}_min"], r[f"{m}_max"], nd)
            if m in paper:
                return f"{ours} / paper {_mean_range(*paper[m], nd=1 if m == 'collisions' else 0)}"
            return ours

        rows.append(
            [
                str(r["mode"]),
                str(int(r["robots"])),
                str(int(r["trials"])),
                f"{_fmt(r['victims_total_mean'], 0)} / paper {PAPER_VICTIMS.get(key[1], '-')}",
                cell("coverage_pct"),
                cell("collisions"),
                cell("victims_found_pct"),
                cell("exploration_time_s", 0),
                cell("false_tags"),
                cell("interaction_effort", 3),
                cell("task_performance", 3),
            ]
        )
    sec.add(
        Table(
            [
                "mode",
                "robots",
                "trials",
                "# victims",
                "% scene explored",
                "# collisions",
                "% victims found",
                "exploration time (s)",
                "false tags",
                "IE",
                "TP",
            ],
            rows,
            "Table 2 replica: mean (range) over participants; paper values after the slash.",
        )
    )
    # Fig. 7 and slopes.
    fits = stats.time_fits(df)
    sec.add(
        Figure(
            fig_time_vs_size(df, fits, fig_dir / f"{name}-fig7-time.png"),
            "Fig. 7: exploration time vs team size; lines are 2nd-order least-squares "
            "fits of the means; hollow squares are the paper's means.",
        )
    )
    srows = []
    for f in fits:
        a, b, c = f.quadratic
        srows.append(
            [
                f.mode,
                f"{f.slope_s_per_robot:.1f}",
                f"{f.slope_ci95[0]:.1f} to {f.slope_ci95[1]:.1f}",
                _fmt(PAPER_SLOPES_S_PER_ROBOT.get(f.mode, float("nan"))),
                f"{a:.3f} n^2 + {b:.2f} n + {c:.1f}",
                f"{f.r2_linear:.2f}",
            ]
        )
    sec.add(
        Table(
            ["mode", "slope (s/robot)", "95 % CI", "paper slope", "2nd-order fit", "R^2 (linear)"],
            srows,
            "Linear least-squares slopes over every trial.",
        )
    )
    # Figs. 8 and 9.
    sec.add(
        Figure(
            fig_bars(
                df,
                "interaction_effort",
                "Interaction effort (Fig. 8)",
                "IE",
                fig_dir / f"{name}-fig8-ie.png",
            ),
            "Fig. 8: IE = operator control time / exploration time (eq. 13).",
        )
    )
    sec.add(
        Figure(
            fig_bars(
                df,
                "task_performance",
                "Task performance (Fig. 9)",
                "TP",
                fig_dir / f"{name}-fig9-tp.png",
            ),
            "Fig. 9: TP (eqs. 14-17), normalised over this experiment's trials.",
        )
    )
    # ANOVAs.
    aov = stats.two_way_anova(df)
    arows = [
        [
            a.metric,
            a.effect,
            f"F({a.df1:.0f}, {a.df2:.0f}) = {a.f_value:.2f}",
            _p(a.p),
            f"{a.effect_size:.3f}",
            (
                f"F(1, 160) = {PAPER_MODE_F[a.metric]:g}, p < 0.001"
                if a.effect == "mode" and a.metric in PAPER_MODE_F
                else ""
            ),
        ]
        for a in aov
    ]
    sec.add(
        Table(
            ["metric", "effect", "F", "p", "partial eta^2", "paper"],
            arows,
            "Two-way ANOVA (mode x team size, between trials, type II sums of squares).",
        )
    )
    rm = stats.repeated_measures_anova(df)
    if rm:
        rrows = [
            [
                a.metric,
                a.effect,
                f"F({a.df1:.0f}, {a.df2:.0f}) = {a.f_value:.2f}",
                _p(a.p),
                _p(a.p_corrected),
                _fmt(a.epsilon if a.epsilon is not None else float("nan"), 3),
                f"{a.effect_size:.3f}",
            ]
            for a in rm
        ]
        sec.add(
            Table(
                [
                    "metric",
                    "effect",
                    "F",
                    "p",
                    "p (Greenhouse-Geisser)",
                    "epsilon",
                    "generalised eta^2",
                ],
                rrows,
                "Repeated-measures ANOVA, participants as subjects.",
            )
        )
    else:
        sec.add(
            "Repeated-measures ANOVA: not computed (fewer than 3 participants with every "
            "mode x team-size cell)."
        )
    pw = stats.power_analysis(df)
    if pw:
        sec.add(
            Table(
                [
                    "metric",
                    "participants",
                    "d_z (semi - teleop)",
                    "achieved power",
                    "needed for 0.8",
                ],
                [
                    [
                        p.metric,
                        str(p.participants),
                        _fmt(p.effect_size_dz, 2),
                        _fmt(p.achieved_power, 3),
                        "-" if p.participants_for_80pct is None else str(p.participants_for_80pct),
                    ]
                    for p in pw
                ],
                "Power of the mode effect: one-tailed paired t-test, alpha 0.05 (the paper: power "
                "> 0.99 for every metric).",
            )
        )
    _ratio_findings(df, fits, aov, findings)
    return sec


def _ratio_findings(df, fits, aov, findings: list[str]) -> None:
    fit = {f.mode: f for f in fits}
    if "semi" in fit and "teleop" in fit:
        s, t = fit["semi"].slope_s_per_robot, fit["teleop"].slope_s_per_robot
        ratio = t / s if s > 0 else float("inf")
        holds = s < t and fit["semi"].slope_ci95[1] < fit["teleop"].slope_ci95[0]
        findings.append(
            "**Semi slope much smaller than teleop slope**: "
            f"{'holds' if holds else 'does not hold'}"
            f" - {s:.1f} vs {t:.1f} s/robot (teleop {ratio:.1f}x semi; paper 6.7 vs 73.2, 10.9x)."
        )
    tele = df[df["mode"] == "teleop"]
    if not tele.empty:
        cov = tele["coverage_pct"].mean()
        findings.append(
            f"**Teleoperation coverage below 100 %**: {'holds' if cov < 100 else 'does not hold'}"
            f" - mean {cov:.1f} % (range {tele['coverage_pct'].min():.1f}-"
            f"{tele['coverage_pct'].max():.1f}; paper 88-93 %)."
        )
    semi = df[df["mode"] == "semi"]
    if not tele.empty and not semi.empty:
        p_of = {a.metric: a.p for a in aov if a.effect == "mode"}
        for metric, better, label in (
            ("interaction_effort", "lower", "IE"),
            ("task_performance", "higher", "TP"),
        ):
            ms, mt = semi[metric].mean(), tele[metric].mean()
            ok = ms < mt if better == "lower" else ms > mt
            sig = p_of.get(metric)
            findings.append(
                f"**{label} {better} in semi**: {'holds' if ok else 'does not hold'} - "
                f"{ms:.3f} vs {mt:.3f} (mode effect p {_p(sig)})."
            )


def _baseline_section(df: pd.DataFrame, fig_dir: Path, findings: list[str]) -> Section:
    sec = Section("Exploration with and without autonomy and learning (`baseline`, Table 3)")
    scenes = sorted(df["scene"].unique())
    sec.add(f"{len(df)} trials on {', '.join(scenes)}; {df['scene_seed'].nunique()} layouts.")
    g = (
        df.groupby(["mode", "robots"])
        .agg(
            trials=("coverage_pct", "size"),
            cov=("coverage_pct", "mean"),
            cov_min=("coverage_pct", "min"),
            cov_max=("coverage_pct", "max"),
            vic=("victims_found_pct", "mean"),
            t=("exploration_time_s", "mean"),
            col=("collisions", "mean"),
        )
        .reset_index()
    )
    order = {
        m: i
        for i, m in enumerate(["semi", "direction", "teleop", "frontier", "coordinated", "auto"])
    }
    g = g.sort_values(by=["mode", "robots"], key=lambda s: s.map(order) if s.name == "mode" else s)
    rows = [
        [
            MODE_LABELS.get(r["mode"], r["mode"]),
            str(int(r["robots"])),
            str(int(r["trials"])),
            _mean_range(r["cov"], r["cov_min"], r["cov_max"]),
            _fmt(PAPER_TABLE3.get((r["mode"], int(r["robots"])), float("nan")), 0),
            _fmt(r["vic"]),
            _fmt(r["t"], 0),
            _fmt(r["col"]),
        ]
        for _, r in g.iterrows()
    ]
    sec.add(
        Table(
            [
                "mode",
                "robots",
                "trials",
                "% scene explored (range)",
                "paper %",
                "% victims found",
                "exploration time (s)",
                "collisions",
            ],
            rows,
            "Table 3 replica.",
        )
    )
    sec.add(Figure(fig_table3(df, fig_dir / "baseline-table3.png"), "Table 3 as bars."))
    cov = g.set_index(["mode", "robots"])["cov"]
    for n in sorted(df["robots"].unique()):
        if ("semi", n) in cov and ("direction", n) in cov:
            a, b = cov[("semi", n)], cov[("direction", n)]
            findings.append(
                f"**MAXQ coverage above direction-based, {n} robot{'s' if n > 1 else ''}**: "
                f"{'holds' if a > b else 'does not hold'} - {a:.1f} % vs {b:.1f} % "
                f"(paper {PAPER_TABLE3.get(('semi', int(n)), '-')} vs "
                f"{PAPER_TABLE3.get(('direction', int(n)), '-')} %)."
            )
        present = [m for m in ("semi", "teleop", "direction") if (m, n) in cov]
        if len(present) == 3:
            ours = sorted(present, key=lambda m: -cov[(m, n)])
            paper = sorted(present, key=lambda m: -PAPER_TABLE3.get((m, int(n)), 0))
            findings.append(
                f"**Table 3 ordering, {n} robot{'s' if n > 1 else ''}**: ours "
                f"{' > '.join(ours)}, paper {' > '.join(paper)} "
                f"({'same' if ours == paper else 'differs'})."
            )
    times = df.groupby(["mode", "robots"])["exploration_time_s"].mean()
    if ("semi", 4) in times and ("teleop", 4) in times and times[("semi", 4)] > 0:
        findings.append(
            f"**Teleoperation time vs MAXQ, 4 robots, cluttered scene**: "
            f"{times[('teleop', 4)] / times[('semi', 4)]:.1f}x (paper 4.8x)."
        )
    return sec


def _scale_section(df: pd.DataFrame, fig_dir: Path, findings: list[str]) -> Section:
    sec = Section("Beyond the paper: 5 to 100 robots per operator (`scale`)")
    cols = {
        "exploration_time_s": 0,
        "coverage_pct": 1,
        "victims_found_pct": 1,
        "interaction_effort": 3,
        "task_performance": 3,
        "help_queue_mean": 2,
        "help_queue_max": 0,
        "help_wait_mean_s": 1,
    }
    cols = {c: nd for c, nd in cols.items() if c in df.columns and df[c].notna().any()}
    g = df.groupby(["mode", "robots"])[list(cols)].mean().reset_index()
    rows = [
        [str(r["mode"]), str(int(r["robots"]))] + [_fmt(r[c], nd) for c, nd in cols.items()]
        for _, r in g.iterrows()
    ]
    sec.add(Table(["mode", "robots", *cols], rows, "Means per mode and team size."))
    sec.add(Figure(fig_scale(df, fig_dir / "scale.png"), "Fan-out: one operator, more robots."))
    semi = df[df["mode"] == "semi"]
    if not semi.empty and "help_wait_mean_s" in df.columns:
        w = semi.groupby("robots")["help_wait_mean_s"].mean()
        ie = semi.groupby("robots")["interaction_effort"].mean()
        sat = [int(n) for n in ie.index if ie[n] >= 0.9]
        findings.append(
            f"**Fan-out (semi)**: IE {ie.iloc[0]:.3f} at {int(ie.index[0])} robots to "
            f"{ie.iloc[-1]:.3f} at {int(ie.index[-1])}; mean wait for the operator "
            f"{w.iloc[0]:.1f} s to {w.iloc[-1]:.1f} s; "
            + (
                f"the operator is busy >= 90 % of the time from {sat[0]} robots on."
                if sat
                else "the operator never saturates (IE < 0.9) in this range."
            )
        )
    return sec


def _questionnaire_section(path: Path, findings: list[str]) -> Section | None:
    try:
        q = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise AnalysisError(f"{path}: not a questionnaire CSV ({type(exc).__name__})") from None
    if not {"participant", "mode", "item", "value"} <= set(q.columns):
        raise AnalysisError(f"{path}: needs the columns participant, mode, item, value")
    if q.empty:
        return None
    sec = Section("Post-experiment questionnaire (Table 4)")
    g = q.groupby(["item", "mode"])["value"].agg(["mean", "std", "count"]).reset_index()
    rows = [
        [
            str(r["item"]),
            str(r["mode"]),
            str(int(r["count"])),
            _fmt(r["mean"], 2),
            _fmt(r["std"], 2),
            _fmt(PAPER_QUESTIONNAIRE.get((r["item"], r["mode"]), float("nan")), 1),
        ]
        for _, r in g.iterrows()
    ]
    sec.add(
        Table(
            ["statement", "mode", "answers", "mean", "sd", "paper mean"],
            rows,
            "5-point Likert (5 strongly agree ... 1 strongly disagree).",
        )
    )
    means = g.set_index(["item", "mode"])["mean"]
    for item, better in (("overall_experience", "higher"), ("felt_stressed", "lower")):
        if (item, "semi") in means and (item, "teleop") in means:
            a, b = means[(item, "semi")], means[(item, "teleop")]
            ok = a > b if better == "higher" else a < b
            findings.append(
                f"**Questionnaire, {item.replace('_', ' ')} {better} in semi**: "
                f"{'holds' if ok else 'does not hold'} - {a:.1f} vs {b:.1f} "
                f"(paper {PAPER_QUESTIONNAIRE[(item, 'semi')]} vs "
                f"{PAPER_QUESTIONNAIRE[(item, 'teleop')]})."
            )
    return sec


# ---------------------------------------------------------------------------- rendering


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` whole or not at all: temp file in the same folder, fsync, rename."""
    import os
    import tempfile

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _md(block: object, level: int) -> list[str]:
    if isinstance(block, str):
        return [block, ""]
    if isinstance(block, Table):
        out = []
        if block.caption:
            out += [f"*{block.caption}*", ""]
        out.append("| " + " | ".join(block.header) + " |")
        out.append("|" + "|".join(" --- " for _ in block.header) + "|")
        out += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in block.rows]
        return [*out, ""]
    if isinstance(block, Figure):
        return [
            f"![{block.caption}]({block.path.parent.name}/{block.path.name})",
            "",
            f"*{block.caption}*",
            "",
        ]
    if isinstance(block, Section):
        out = ["#" * level + " " + block.title, ""]
        for b in block.blocks:
            out += _md(b, level + 1)
        return out
    raise TypeError(type(block))


def _bold_html(text: str) -> str:
    parts = html.escape(text).split("**")
    return "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts)).replace("`", "")


def _html(block: object, level: int) -> list[str]:
    if isinstance(block, str):
        if block.startswith("- "):
            items = [ln[2:] for ln in block.splitlines() if ln.startswith("- ")]
            return ["<ul>"] + [f"<li>{_bold_html(i)}</li>" for i in items] + ["</ul>"]
        return [f"<p>{_bold_html(block)}</p>"]
    if isinstance(block, Table):
        out = ["<table>"]
        if block.caption:
            out.append(f"<caption>{html.escape(block.caption)}</caption>")
        out.append("<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in block.header) + "</tr>")
        out += [
            "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in block.rows
        ]
        return [*out, "</table>"]
    if isinstance(block, Figure):
        data = base64.b64encode(block.path.read_bytes()).decode("ascii")
        return [
            f'<figure><img alt="{html.escape(block.caption)}" '
            f'src="data:image/png;base64,{data}"><figcaption>'
            f"{html.escape(block.caption)}</figcaption></figure>"
        ]
    if isinstance(block, Section):
        h = min(level, 6)
        out = [f"<h{h}>{_bold_html(block.title)}</h{h}>"]
        for b in block.blocks:
            out += _html(b, level + 1)
        return out
    raise TypeError(type(block))


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222}table{border-collapse:collapse;margin:1em 0;font-size:13px}td,th{border:1px solid
#bbb;padding:3px 6px;text-align:left}th{background:#eee}caption{caption-side:top;
text-align:left;font-style:italic;margin-bottom:4px}img{max-width:100%}figcaption{font-size:13px;
font-style:italic}"""


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote."""

    markdown: Path
    html: Path
    figures: tuple[Path, ...]
    findings: tuple[str, ...]


def build_sections(df: pd.DataFrame, fig_dir: Path) -> tuple[list[Section], list[str]]:
    """The report's sections and its findings, from a frame of every trial (with TP)."""
    sections: list[Section] = []
    findings: list[str] = []
    for name in RATIO_EXPERIMENTS:
        d = df[df["experiment"] == name]
        if not d.empty:
            sections.append(_ratio_section(name, d, fig_dir, findings))
    d = df[df["experiment"] == "baseline"]
    if not d.empty:
        sections.append(_baseline_section(d, fig_dir, findings))
    d = df[df["experiment"] == "scale"]
    if not d.empty:
        sections.append(_scale_section(d, fig_dir, findings))
    return sections, findings


def write_report(
    results_dir: str | Path, out_dir: str | Path | None = None, tp: TPConfig | None = None
) -> ReportFiles:
    """Analyse every trial record under ``results_dir`` and write the report.

    Args:
        results_dir: A folder with ``*.jsonl`` trial records (or a ``results/`` folder of them).
        out_dir: Where ``report.md``, ``report.html`` and ``figures/`` go (default:
            ``results_dir``).
        tp: Task-performance weights and collision offset.

    Raises:
        AnalysisError: No records, or a bad results line.
    """
    tp = tp if tp is not None else TPConfig()
    results_dir = Path(results_dir)
    out = Path(out_dir) if out_dir is not None else results_dir
    records = stats.load_records(results_dir)
    df = stats.add_task_performance(stats.records_frame(records), tp)
    fig_dir = out / "figures"
    sections, findings = build_sections(df, fig_dir)
    qpath = results_dir / "questionnaire.csv"
    if qpath.is_file():
        qsec = _questionnaire_section(qpath, findings)
        if qsec is not None:
            sections.append(qsec)
    if not sections:
        raise AnalysisError(
            f"{results_dir}: no records of a known experiment (ratio, study, baseline, scale); "
            f"found {sorted(df['experiment'].unique())}"
        )
    intro = Section("usarteam study report")
    intro.add(
        f"{len(df)} trials from {results_dir} "
        f"({', '.join(f'{k}: {v}' for k, v in df['experiment'].value_counts().items())}). "
        f"TP weights {tuple(round(w, 3) for w in tp.weights)}, collision offset "
        f"{tp.collision_offset:g}. Paper values are from its Tables 2-3 and section 5.2."
    )
    holds = Section("What holds, what differs")
    holds.add("\n".join(f"- {f}" for f in findings) if findings else "No finding to compare.")
    doc = [intro, holds, *sections]
    md_lines: list[str] = []
    html_lines = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        "<title>usarteam study report</title>",
        f"<style>{_CSS}</style></head><body>",
    ]
    for i, sec in enumerate(doc):
        md_lines += _md(sec, 1 if i == 0 else 2)
        html_lines += _html(sec, 1 if i == 0 else 2)
    html_lines.append("</body></html>")
    md_path = write_text_atomic(out / "report.md", "\n".join(md_lines) + "\n")
    html_path = write_text_atomic(out / "report.html", "\n".join(html_lines) + "\n")
    figures = tuple(sorted(fig_dir.glob("*.png"))) if fig_dir.is_dir() else ()
    return ReportFiles(md_path, html_path, figures, tuple(findings))
