"""The report's figures, each a PNG written atomically (matplotlib, Agg backend, imported when a
figure is drawn): the training curves of each table group, box plots of the test metrics per
scenario and group, the epistemic uncertainty, HPA-MoEC's uncertainty branch, and the test
metrics against the training budget."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from hpamoec.agents.methods import method_spec
from hpamoec.experiments.report.inputs import read_episodes, read_progress
from hpamoec.experiments.report.tables import GROUPS, SCENARIO_SHORT, label, short_label
from hpamoec.utils.io import atomic_savefig

# (metric, panel title, y label, scale applied to the values for display)
BOX_METRICS = (("AR", "Average reward", "AR", 1.0), ("AS", "Average speed", "AS [m/s]", 1.0),
               ("VS", "Steering variance", "VS [10$^{-3}$ rad$^2$]", 1e3),
               ("VA", "Accel. variance", "VA [m$^2$/s$^4$]", 1.0))
EU_KEYS = (("train/sigma2_e", "Average"), ("train/sigma2_e_o0", "Left lane change (LLC)"),
           ("train/sigma2_e_o1", "Lane keeping (LK)"), ("train/sigma2_e_o2", "Right lane change (RLC)"))
BUDGET_METRICS = (("AR", "AR"), ("AS", "AS [m/s]"), ("CR_episode", "CR per episode [%]"), ("VA", "VA [m²/s⁴]"))


def _colors() -> dict[str, Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    # tab10 slots; w/o EU-E shares red with SAC-C (never in the same figure), grey is the rule driver's
    slots = {"hpa-moec": 0, "sac-h": 1, "ppo-h": 2, "sac-c": 3, "dqn": 4, "hpa-mo": 5, "hpa": 6, "da-mo": 9,
             "hpa-moec-no-eu": 3}
    c = {m: cmap(i) for m, i in slots.items()}
    c["rule"] = (0.45, 0.45, 0.45, 1.0)
    c["rule-hybrid"] = (0.7, 0.7, 0.7, 1.0)
    return c


def _style():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8,
                         "xtick.labelsize": 8, "ytick.labelsize": 8, "axes.spines.top": False,
                         "axes.spines.right": False, "savefig.dpi": 200, "figure.dpi": 100})
    return plt


def smoothed_curve(steps: np.ndarray, values: np.ndarray, window: int, weights: np.ndarray | None = None):
    """Trailing moving average over ``window`` points (weighted: sum(values) / sum(weights))."""
    import pandas as pd

    v = pd.Series(values, dtype=float)
    if weights is None:
        return v.rolling(window, min_periods=1).mean().to_numpy()
    w = pd.Series(weights, dtype=float)
    return (v.rolling(window, min_periods=1).sum() / w.rolling(window, min_periods=1).sum().clip(lower=1e-12)).to_numpy()


def seed_band(curves: Sequence[tuple[np.ndarray, np.ndarray]], points: int = 200):
    """Mean and std over seeds of curves ``(steps, values)`` on a common step grid (interpolated
    inside the range every seed covers)."""
    curves = [(s, v) for s, v in curves if len(s)]
    if not curves:
        return None
    lo = max(float(s[0]) for s, _ in curves)
    hi = min(float(s[-1]) for s, _ in curves)
    if hi <= lo:
        hi = max(float(s[-1]) for s, _ in curves)
    grid = np.linspace(lo, hi, points)
    ys = np.stack([np.interp(grid, s, v) for s, v in curves])
    return grid, ys.mean(0), (ys.std(0, ddof=1) if len(ys) > 1 else np.zeros_like(grid)), len(ys)


def training_curves(runs: Mapping[int, Path]) -> dict[str, list]:
    out = {"reward": [], "cr": []}
    for run_dir in runs.values():
        path = run_dir / "episodes.csv"
        if not path.exists():
            continue
        df = read_episodes(path)  # rows in step order (checked)
        ret = df["return_base"]
        unsafe = 100.0 * np.maximum(df["collision"].to_numpy(float), df["offroad"].to_numpy(float)) \
            if "collision" in df else df["CR_episode"].to_numpy(float)
        window = int(np.clip(len(df) // 10, 1, 100))  # Interpretation: 10 % of the run's episodes, <= 100
        steps = df["step"].to_numpy(float)
        out["reward"].append((steps, smoothed_curve(steps, ret.to_numpy(float), window)))
        out["cr"].append((steps, smoothed_curve(steps, unsafe, window)))
    return out


def _plot_band(ax, band, color, name, lo: float = -np.inf, hi: float = np.inf):
    """Mean line and a ±1 std band, clipped to the quantity's range [lo, hi]."""
    grid, mean, std, n = band
    ax.plot(grid, mean, color=color, lw=1.4, label=f"{name} ({n} seed{'s' if n > 1 else ''})")
    if n > 1:
        ax.fill_between(grid, np.clip(mean - std, lo, hi), np.clip(mean + std, lo, hi), color=color, alpha=0.2, lw=0)


def _steps_axis(ax):
    from matplotlib.ticker import EngFormatter

    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.set_xlabel("training transitions (all roads)")
    ax.grid(alpha=0.3, lw=0.5)


def figure_training(runs, group: str, path: Path) -> Path | None:
    """(a) total reward per episode and (b) collision rate during training for one group."""
    colors = _colors()
    members = [m for m in GROUPS[group][1] if m in runs and method_spec(m).learns]
    curves = {m: training_curves(runs[m]) for m in members}
    members = [m for m in members if curves[m]["reward"]]
    if not members:
        return None
    plt = _style()
    fig, axes = plt.subplots(1, 2, figsize=(7.2, 2.9), constrained_layout=True)
    for m in members:
        for ax, key in zip(axes, ("reward", "cr")):
            band = seed_band(curves[m][key])
            if band is not None:
                _plot_band(ax, band, colors[m], label(m), *((0.0, 100.0) if key == "cr" else ()))
    axes[0].set_ylabel("total reward per episode")
    axes[0].set_title("(a) Total reward")
    axes[1].set_ylabel("episodes ending in a collision [%]")
    axes[1].set_title("(b) Collision rate")
    axes[1].set_ylim(bottom=0)
    for ax in axes:
        _steps_axis(ax)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 5), frameon=False)
    fig.suptitle(f"Training: {GROUPS[group][0].lower()} (mean ± std over seeds, moving average)", fontsize=9)
    atomic_savefig(fig, path)
    return path


def figure_test_boxes(episodes, scenario: str, group: str, path: Path) -> Path | None:
    """Box plots of AR, AS, VS, VA over every test episode (all seeds pooled) per method."""
    colors = _colors()
    df = episodes[episodes["scenario"] == scenario]
    members = [m for m in GROUPS[group][1] if (df["method"] == m).any()]
    if not members:
        return None
    plt = _style()
    fig, axes = plt.subplots(1, 4, figsize=(8.0 if len(members) <= 4 else 9.6, 3.0), constrained_layout=True)
    names = [short_label(m) for m in members]
    for ax, (key, title, ylabel, scale), letter in zip(axes, BOX_METRICS, "abcd"):
        data = [scale * df.loc[df["method"] == m, key].to_numpy(float) for m in members]
        bp = ax.boxplot(data, tick_labels=names, patch_artist=True, widths=0.6, showmeans=True,
                        medianprops={"color": "black", "lw": 1},
                        meanprops={"marker": "D", "markersize": 3, "markerfacecolor": "white", "markeredgecolor": "black"},
                        flierprops={"marker": ".", "markersize": 3, "alpha": 0.5})
        for patch, m in zip(bp["boxes"], members):
            patch.set_facecolor(colors[m])
            patch.set_alpha(0.6)
        ax.set_title(f"({letter}) {title}")
        ax.set_ylabel(ylabel)
        ax.tick_params(axis="x", rotation=45)
        for t in ax.get_xticklabels():
            t.set_horizontalalignment("right")
        ax.grid(axis="y", alpha=0.3, lw=0.5)
    n = df.groupby("method").size()
    fig.suptitle(f"{SCENARIO_SHORT.get(scenario, scenario)}, {group}: {int(n.max())} episodes per method, "
                 f"seeds pooled; ◇ mean", fontsize=9)
    atomic_savefig(fig, path)
    return path


def figure_eu(runs, path: Path) -> Path | None:
    """Epistemic uncertainty sigma^2_e during training: average and per lane decision."""
    colors = _colors()
    data: dict[str, list] = {}
    for m in ("hpa-moec", "hpa-moec-no-eu"):
        if m not in runs:
            continue
        frames = []
        for run_dir in runs[m].values():
            p = run_dir / "progress.csv"
            if p.exists():
                df = read_progress(p)
                if "train/sigma2_e" in df:
                    frames.append(df.dropna(subset=["train/sigma2_e"]).sort_values("step"))
        if frames:
            data[m] = frames
    if not data:
        return None
    plt = _style()
    fig, axes = plt.subplots(2, 2, figsize=(7.2, 4.6), sharex=True, constrained_layout=True)
    for ax, (key, title), letter in zip(axes.flat, EU_KEYS, "abcd"):
        for m, frames in data.items():
            curves = [(f["step"].to_numpy(float), smoothed_curve(f["step"].to_numpy(float), f[key].to_numpy(float),
                                                                 max(1, len(f) // 20)))
                      for f in frames if key in f]
            band = seed_band(curves)
            if band is not None:
                _plot_band(ax, band, colors[m], label(m), 0.0)
        ax.set_title(f"({letter}) {title}")
        ax.set_ylabel(r"epistemic uncertainty $\sigma_e^2$")
        _steps_axis(ax)
        ax.set_ylim(bottom=0)
    for ax in axes[0]:
        ax.set_xlabel("")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), frameon=False)
    fig.suptitle("Epistemic uncertainty of the chosen parameters during training (mean ± std over seeds)",
                 fontsize=9)
    atomic_savefig(fig, path)
    return path


def figure_exploration(runs: Mapping[int, Path], path: Path, threshold: float | None = None) -> Path | None:
    """HPA-MoEC's uncertainty branch against training transitions (docs/agent.md, "Exploration
    scale"): (a) varsigma sigma^2_e(s) against sigma^2_th, (b) the share of decisions taken in the
    uncertainty branch, (c) the entropy of the option softmax while the branch is active, (d) the
    share of those decisions that picked the most uncertain option. ``runs``: seed -> run folder."""
    frames = []
    for run_dir in runs.values():
        p = Path(run_dir) / "progress.csv"
        if p.exists():
            df = read_progress(p)
            if all(k in df for k in ("train/sigma2_e", "train/varsigma", "train/explore_share")):
                frames.append(df.dropna(subset=["train/sigma2_e"]).sort_values("step"))
    if not frames:
        return None
    if threshold is None:
        from hpamoec.utils.runlog import read_run_config

        cfg = read_run_config(Path(next(iter(runs.values()))) / "config.json").get("agent", {})
        threshold = cfg.get("sigma_threshold") if isinstance(cfg, dict) else None
    plt = _style()
    fig, axes = plt.subplots(2, 2, figsize=(7.2, 4.6), sharex=True, constrained_layout=True)
    color = _colors()["hpa-moec"]
    panels = [(lambda f: f["train/varsigma"] * f["train/sigma2_e"], r"(a) $\varsigma\,\sigma_e^2(s)$ vs $\sigma^2_{e,th}$", None),
              (lambda f: f["train/explore_share"], "(b) share in the uncertainty branch", (0.0, 1.0)),
              (lambda f: f.get("train/option_entropy"), "(c) option entropy while active [nats]", (0.0, np.log(3) * 1.05)),
              (lambda f: f.get("train/picked_most_uncertain"), "(d) picked the most uncertain option", (0.0, 1.05))]
    for ax, (get, title, ylim) in zip(axes.flat, panels):
        curves = []
        for f in frames:
            v = get(f)
            if v is None:
                continue
            ok = v.notna().to_numpy()
            steps = f["step"].to_numpy(float)[ok]
            curves.append((steps, v.to_numpy(float)[ok]))
        band = seed_band(curves)
        if band is not None:
            _plot_band(ax, band, color, label("hpa-moec"), *(ylim or (0.0, np.inf)))
        ax.set_title(title, fontsize=8)
        _steps_axis(ax)
        if ylim:
            ax.set_ylim(*ylim)
    if threshold:
        axes[0, 0].axhline(threshold, color="k", lw=0.8, ls="--", label=r"$\sigma^2_{e,th}$")
        axes[0, 0].set_yscale("log")
    axes[1, 0].axhline(np.log(3), color="0.5", lw=0.8, ls=":", label="uniform (log 3)")
    axes[1, 1].axhline(1 / 3, color="0.5", lw=0.8, ls=":", label="uniform (1/3)")
    for ax in axes.flat:
        ax.legend(fontsize=6, frameon=False)
    for ax in axes[0]:
        ax.set_xlabel("")
    atomic_savefig(fig, path)
    return path


def figure_budget(btab, group: str, path: Path) -> Path | None:
    """Test metrics (sim) against training transitions: mean over seeds and its 95 % bootstrap CI;
    the rule driver as a dashed line."""
    colors = _colors()
    members = [m for m in GROUPS[group][1] if (btab["method"] == m).any()]
    learned = [m for m in members if method_spec(m).learns]
    if not learned:
        return None
    plt = _style()
    fig, axes = plt.subplots(1, len(BUDGET_METRICS), figsize=(9.6, 2.9), constrained_layout=True)
    for ax, (key, ylabel), letter in zip(axes, BUDGET_METRICS, "abcd"):
        for m in members:
            sel = btab[(btab["method"] == m) & (btab["metric"] == key)]
            if not method_spec(m).learns:
                ax.axhline(float(sel["mean"].iloc[0]), color=colors[m], lw=1.0, ls="--", label=label(m))
                continue
            x = sel["budget"].to_numpy(float)
            ax.plot(x, sel["mean"], color=colors[m], marker="o", ms=3, lw=1.3,
                    label=f"{label(m)} ({int(sel['seeds'].max())} seeds)")
            if np.isfinite(sel["ci_lo"].to_numpy(float)).all():
                ax.fill_between(x, sel["ci_lo"], sel["ci_hi"], color=colors[m], alpha=0.15, lw=0)
        ax.set_xlim(0, None)  # linear: the evaluation points crowd at the end (the checkpoint window)
        ax.set_title(f"({letter}) {ylabel}")
        _steps_axis(ax)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 6), frameon=False)
    n = int(btab["episodes"].max())
    fig.suptitle(f"Test with rule-based SVs against the training budget: {GROUPS[group][0].lower()}\n"
                 f"({n} test episodes per point; mean and 95 % bootstrap CI over seeds)", fontsize=9)
    atomic_savefig(fig, path)
    return path
