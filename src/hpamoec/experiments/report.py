"""``hpamoec report``: the paper's tables and figures, regenerated from a sweep folder.

Reads the sweep layout of :mod:`hpamoec.experiments.sweep` (``<method>/seed<S>/eval/<scenario>.csv``
for the tables and box plots, ``episodes.csv`` for the training curves, ``progress.csv`` for the
epistemic uncertainty) and writes to ``REPORT_DIR`` (default ``RUNS_DIR/report``):

- ``report.md``: every table and figure on one page;
- ``settings.json``: the sweep settings reported on (the folders' sweep.json, merged) and the
  folders (``sweeps``); ``hpamoec compare`` reads it to check that columns may be paired;
- ``table_<scenario>_<group>.md`` / ``.tex``: the paper's table layout (group ``comparison``:
  DQN, SAC-C, PPO-H, SAC-H, HPA-MoEC; ``ablation``: HPA-MoEC, HPA-Mo, HPA, DA-Mo, w/o EU-E; both
  end with the rule-based driver), cells ``mean ± std`` over seeds, and the paper's published
  numbers in a row labelled "paper" under each method the paper reports for that scenario;
- ``summary.csv`` (scenario, method, metric, mean, std, seeds) and ``per_seed.csv`` (each seed's
  value of each metric): the numbers behind the tables at full precision;
- ``fig_train_<group>.png``: (a) total reward per training episode and (b) collision rate of
  training episodes vs transitions, smoothed, mean over seeds with a ±1 std band;
- ``fig_test_<scenario>_<group>.png``: box plots of AR, AS, VS, VA over all test episodes;
- ``fig_eu.png``: epistemic uncertainty during training, (a) average and (b-d) per lane decision
  (LLC, LK, RLC), HPA-MoEC vs w/o EU-E.
- with ``--eval-at`` milestones: ``budget.csv`` / ``table_budget.md`` (test metrics against the
  training budget) and ``trend.csv`` / ``trend.md`` ("does training help?": each method's final
  budget minus its first milestone, paired by seed, :func:`trend_rows`).
- ``health.csv`` / ``health.md``: each learning run's training-health signals over its last 10 % of
  training (:func:`health_rows`), where its progress.csv logged them.

How a table cell is computed: for every seed, the metric over that seed's test episodes (the
mean; for CR per step the pooled rate ``100 * unsafe episodes / decision steps``, as
:func:`hpamoec.envs.metrics.aggregate`); then the mean and the sample standard deviation
(``ddof = 1``) of those per-seed values. Methods missing from the sweep are left out.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from hpamoec.agents.health import PROGRESS_RANGES as HEALTH_RANGES, TABLE as HEALTH_TABLE
from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.experiments.paper_results import PAPER_TABLES, paper_row
from hpamoec.utils.io import atomic_savefig

#: Table groups: (name, title, methods in the paper's row order). The rule driver closes each.
GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "comparison": ("Comparison with the baselines", ("dqn", "sac-c", "ppo-h", "sac-h", "hpa-moec", "rule", "rule-hybrid")),
    "ablation": ("Ablation study", ("hpa-moec", "hpa-mo", "hpa", "da-mo", "hpa-moec-no-eu", "rule", "rule-hybrid")),
}
SCENARIO_SHORT = {"sim": "Test with rule-based SVs", "highd": "Test in HighD"}
SCENARIO_TITLES = {"sim": "Test with rule-based SVs (simulated highway)", "highd": "Test in the HighD dataset",
                   "sim_best": "Test with rule-based SVs, best validation checkpoint (checkpoints/best.pt)",
                   "highd_best": "Test in the HighD dataset, best validation checkpoint (checkpoints/best.pt)"}
# the "scenarios" of the tables: an eval/<name>.csv per run; *_best test checkpoints/best.pt
# (sweeps with validation; docs/experiments.md), the others the final checkpoint
REPORT_SCENARIOS = ("sim", "highd", "sim_best", "highd_best")
SETTINGS_FILE = "settings.json"  # REPORT/settings.json: the settings of the sweep(s) reported on

# (metric key, Markdown header, LaTeX header, format)
TABLE_COLUMNS = (
    ("AR", "AR", r"\textbf{AR}", "{:.3f}"),
    ("AS", "AS [m/s]", r"\textbf{AS} [m/s]", "{:.2f}"),
    ("NL", "NL", r"\textbf{NL}", "{:.2f}"),
    ("NL_crossings", "NL crossings", r"\textbf{NL} crossings", "{:.2f}"),
    ("VS", "VS [rad²]", r"\textbf{VS} [rad$^2$]", "{:.4f}"),
    ("VA", "VA [m²/s⁴]", r"\textbf{VA} [m$^2$/s$^4$]", "{:.3f}"),
    ("CR_step", "CR per step [%]", r"\textbf{CR} step [\%]", "{:.3f}"),
    ("CR_episode", "CR per episode [%]", r"\textbf{CR} episode [\%]", "{:.2f}"),
)
TABLE_METRICS = tuple(c[0] for c in TABLE_COLUMNS)
# (metric, panel title, y label, scale applied to the values for display)
BOX_METRICS = (("AR", "Average reward", "AR", 1.0), ("AS", "Average speed", "AS [m/s]", 1.0),
               ("VS", "Steering variance", "VS [10$^{-3}$ rad$^2$]", 1e3),
               ("VA", "Accel. variance", "VA [m$^2$/s$^4$]", 1.0))
EU_KEYS = (("train/sigma2_e", "Average"), ("train/sigma2_e_o0", "Left lane change (LLC)"),
           ("train/sigma2_e_o1", "Lane keeping (LK)"), ("train/sigma2_e_o2", "Right lane change (RLC)"))
PAPER_LABEL = "paper"


def label(method: str) -> str:
    """Display name; the paper's 'w/o EU-E' is typeset with its script E."""
    return "w/o EU-$\\mathcal{E}$" if method == "hpa-moec-no-eu" else method_spec(method).label


def short_label(method: str) -> str:
    return {"rule": "Rule-based", "rule-hybrid": "Rule-based (hybrid, state)"}.get(method) or label(method)


# ---------------------------------------------------------------------------------------------
# reading a sweep
# ---------------------------------------------------------------------------------------------
def discover_runs(runs_dir: str | Path) -> dict[str, dict[int, Path]]:
    """``{method: {seed: run_dir}}`` of every ``<method>/seed<S>`` folder, methods in METHODS order."""
    runs_dir = Path(runs_dir)
    if not runs_dir.is_dir():
        raise FileNotFoundError(f"no sweep folder at {runs_dir}")
    out: dict[str, dict[int, Path]] = {}
    for method in METHODS:
        mdir = runs_dir / method
        if not mdir.is_dir():
            continue
        seeds = {}
        for d in mdir.iterdir():
            if d.is_dir() and d.name.startswith("seed") and d.name[4:].isdigit():
                seeds[int(d.name[4:])] = d
        if seeds:
            out[method] = dict(sorted(seeds.items()))
    return out


def discover_sweeps(runs_dirs: str | Path | Sequence[str | Path]) -> tuple[dict[str, dict[int, Path]], dict[str, Any]]:
    """The runs of one or more sweep folders as one sweep: ``({method: {seed: run_dir}}, settings)``.

    One folder: its runs and its sweep.json (``{}`` without one). Several (e.g. seeds 0-2 in one
    folder and 3-5 in another): each must have a sweep.json, and they must agree on
    ``sweep.COMPARABLE_KEYS``, what trains a run and what tests it; a method's seed may come from one
    folder only. The settings returned are the first folder's, with ``methods`` and ``seeds``
    merged. ``highd_dir`` is not compared: it is a path relative to where each sweep ran."""
    from hpamoec.experiments.sweep import SWEEP_FILE, comparable_diff, load_settings
    from hpamoec.utils.runlog import describe_diff

    dirs = [Path(runs_dirs)] if isinstance(runs_dirs, (str, Path)) else [Path(d) for d in runs_dirs]
    if not dirs:
        raise ValueError("no sweep folder given")
    if len(dirs) == 1:
        d = dirs[0]
        runs = discover_runs(d)
        return runs, (load_settings(d) if (d / SWEEP_FILE).is_file() else {})
    runs: dict[str, dict[int, Path]] = {}
    settings: dict[str, Any] = {}
    for d in dirs:
        found = discover_runs(d)  # FileNotFoundError naming a missing folder
        if not (d / SWEEP_FILE).is_file():
            raise FileNotFoundError(f"{d} has no {SWEEP_FILE}: a report of several folders needs each one's "
                                    f"settings to check that they ran the same sweep")
        mine = load_settings(d)
        if not settings:
            settings = dict(mine)
        else:
            diff = comparable_diff(settings, mine)
            if diff:
                raise ValueError(f"{d} ran other settings than {dirs[0]} ({describe_diff(diff, f'in {dirs[0]}', f'in {d}')}"
                                 f"); a report merges only folders of the same sweep")
            settings["methods"] = [m for m in METHODS if m in set(settings["methods"]) | set(mine["methods"])]
            settings["seeds"] = sorted(set(settings["seeds"]) | set(mine["seeds"]))
        for method, seeds in found.items():
            for seed, run_dir in seeds.items():
                other = runs.get(method, {}).get(seed)
                if other is not None:
                    raise ValueError(f"{method} seed {seed} is in two folders ({other} and {run_dir}); "
                                     f"a report takes each run once: leave one folder out or remove one copy")
                runs.setdefault(method, {})[seed] = run_dir
    runs = {m: dict(sorted(runs[m].items())) for m in METHODS if m in runs}
    return runs, settings


EVAL_COLUMNS = ("episode", "collision", "offroad", "steps", *(m for m in TABLE_METRICS if m not in ("CR_step", "NL_crossings")))


# Physical ranges of the numbers the report reads, (low, high, what): a value outside is a damaged
# or edited file, refused naming the file, line and column (docs/experiments.md, "Where errors go").
# AR is R_base mapped onto [0, 1]; AS a mean speed, signed: a vehicle of the sim moves within
# highway-env's [-40, 40] m/s, so an ego that brakes through 0 reverses and an episode's mean can be
# below 0 (seen: SAC-C on the HighD replay); +-100 m/s (360 km/h) is beyond any; VS the variance of a steering angle within [-pi/2, pi/2]; VA of an acceleration within
# [-100, 100] m/s^2; CR in %; collision and offroad are flags (0 or 1), the exploration share a share.
EVAL_RANGES: dict[str, tuple[float, float, str]] = {
    "episode": (0, math.inf, "an episode index"), "AR": (0, 1, "R_base mapped onto [0, 1]"),
    "AS": (-100, 100, "a signed speed in m/s"), "NL": (0, math.inf, "a count"), "NL_crossings": (0, math.inf, "a count"), "VS": (0, (math.pi / 2) ** 2, "rad^2"),
    "VA": (0, 1e4, "m^2/s^4"), "CR_step": (0, 100, "a rate in %"), "CR_episode": (0, 100, "a rate in %"),
    "collision": (0, 1, "a flag"), "offroad": (0, 1, "a flag"), "steps": (0, math.inf, "a count"),
}
# an episode's collision and road departure are flags (envs/metrics.py): 0 or 1, nothing between
FLAG_COLUMNS = ("collision", "offroad")
# episodes.csv: a training episode's row holds the same metrics as a test episode's (envs/metrics.py)
EPISODE_RANGES = {"step": (0, math.inf, "a step"), "length": (0, math.inf, "a count"),
                  **{k: (-math.inf, math.inf, "a return") for k in ("return_base", "return_total", "return_safe",
                                                                    "return_gen", "return_0", "return_1")},
                  "duration": (0, math.inf, "seconds"),
                  **{k: v for k, v in EVAL_RANGES.items() if k != "episode"}}
# the columns the training curves and returns read (a learning run's episodes.csv holds all of them)
EPISODE_COLUMNS = ("step", "return_base")
# (signal, header, shown as a % share or a mean |w|): health.md's columns, declared in agents/health.py
HEALTH_SIGNALS = tuple((sig.key, sig.label, sig.kind) for sig in HEALTH_TABLE)
# envs/actions.py LANE_EVENTS, spelt here so that the report imports no simulator (tests/experiments/
# test_report_inputs.py checks that the two agree)
LANE_EVENT_KEYS = ("requests", "offroad_requests", "completed", "aborted")
PROGRESS_RANGES = {"step": (0, math.inf, "a step"), "train/varsigma": (0, math.inf, "a weight >= 0"),
                   "train/explore_share": (0, 1, "a share"),
                   **{k: (0, math.inf, "a variance") for k in ("train/sigma2_e", "train/sigma2_e_o0",
                                                             "train/sigma2_e_o1", "train/sigma2_e_o2")},
                   **HEALTH_RANGES,  # every training-health signal (agents/health.py)
                   # lane-change events per 1,000 decisions (docs/agent.md)
                   **{f"lane/{k}": (0, 1000, "events per 1,000 decisions") for k in LANE_EVENT_KEYS}}
_REDO = "delete it and re-run the sweep to redo it"


def read_table(path: Path, columns: Sequence[str] = ("step",),
               ranges: Mapping[str, tuple[float, float, str]] | None = None, sparse: bool = False,
               blank: Sequence[str] = (), redo: str = _REDO):
    """A CSV the report reads, as a DataFrame; a damaged file is a one-line ValueError naming it
    (the report never drops a file silently): empty, cut mid-line, unparsable, missing ``columns``,
    or a cell of ``columns`` / ``ranges`` that is not a finite number within its range (naming the
    line and column). ``sparse``: empty cells are allowed outside ``step`` (progress.csv rows
    leave keys that were not logged at that step empty); ``blank``: columns whose empty cells mean
    "not measured". ``redo``: how to redo the file, ending each message."""
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{path} is empty (no CSV header); {redo}") from None
    except UnicodeDecodeError as exc:  # worded as utils/io.py read_csv_frame words it
        raise ValueError(f"{path} is damaged: not UTF-8 text ({exc.reason} at byte {exc.start}); {redo}") from None
    except pd.errors.ParserError as exc:
        detail = " ".join(str(exc).split())[:160]
        raise ValueError(f"{path} is not a readable CSV ({detail}); {redo}") from None
    with open(path, "rb") as fh:  # every writer ends a row with a newline: a file without one was cut
        fh.seek(-1, 2)
        if fh.read(1) != b"\n":
            raise ValueError(f"{path} ends mid-line (truncated: no newline after its last row); {redo}")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{path} lacks the column(s) {missing}; {redo}")
    ranges = dict(ranges or {})
    for col in [c for c in df.columns if c in columns or c in ranges]:  # the file's order: the first bad cell
        df[col] = _checked_column(df[col], path, col, ranges.get(col, (-math.inf, math.inf, "a number")),
                                  blank_ok=(sparse and col != "step") or col in blank, redo=redo)
    return df


def _checked_column(raw, path: Path, col: str, rule: tuple[float, float, str], blank_ok: bool, redo: str = _REDO):
    """``raw`` as floats, or a ValueError naming the file, the CSV line (header = line 1), the
    column and the rule at the first cell that is not a number, empty, not finite, outside or,
    in a :data:`FLAG_COLUMNS` column, neither 0 nor 1."""
    import pandas as pd

    values = pd.to_numeric(raw, errors="coerce").astype(float)
    lo, hi, what = rule
    problems = ((raw.notna() & values.isna(), "is not a number"),
                (raw.isna() & (not blank_ok), "is empty (truncated?)"),
                (values.notna() & ~np.isfinite(values.fillna(0.0)), "is not finite"),
                (values.notna() & np.isfinite(values.fillna(0.0)) & ((values < lo) | (values > hi)),
                 f"is outside [{lo:g}, {hi:g}] ({what})"),
                (values.notna() & ~values.isin([0.0, 1.0]) & (col in FLAG_COLUMNS),
                 "is neither 0 nor 1 (a flag: the episode ended so or it did not)"))
    for bad, rule_text in problems:
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            cell = raw.iloc[i]
            shown = "" if pd.isna(cell) else f" = {str(cell)[:40]}"
            raise ValueError(f"{path} line {i + 2}: column {col!r}{shown} {rule_text}; {redo}")
    return values


def _expected_episodes(csv: Path) -> int | None:
    """The episode count an evaluation CSV must hold: from its JSON summary beside it, else the
    sweep's settings (``RUNS_DIR/sweep.json``)."""
    for meta in (csv.with_suffix(".json"), csv.parents[3] / "sweep.json" if len(csv.parents) > 3 else None):
        if meta is None or not meta.is_file():
            continue
        try:
            n = json.loads(meta.read_text()).get("episodes")
        except (ValueError, AttributeError):
            raise ValueError(f"{meta} is not a readable JSON object (damaged?); it gives the episode count of "
                             f"{csv}") from None
        if isinstance(n, int):
            return n
    return None


def legacy_nl(df) -> None:
    """A table (an eval CSV, a per_seed.csv) written before 2026-12-22, when NL counted lane-boundary
    crossings (envs/metrics.py): that count becomes ``NL_crossings`` and ``NL``, the completed lane
    changes, is NaN (not measured; "–" in the tables). Tables with ``NL_crossings`` are left alone."""
    if "NL_crossings" not in df.columns and "NL" in df.columns:
        df["NL_crossings"], df["NL"] = df["NL"], math.nan


def read_eval_csv(csv: Path):
    """One run's evaluation CSV, checked whole: every metric column, episodes 0..n-1 once each,
    n as recorded (a truncated file is refused, not averaged)."""
    df = read_table(csv, EVAL_COLUMNS, EVAL_RANGES)
    legacy_nl(df)
    n = _expected_episodes(csv)
    episodes = sorted(int(e) for e in df["episode"]) if df["episode"].notna().all() else None
    if episodes is None or episodes != list(range(len(df))) or (n is not None and len(df) != n):
        want = f"{n} episodes" if n is not None else "episodes 0..n-1 once each"
        raise ValueError(f"{csv} holds {len(df)} rows, expected {want} (truncated or damaged); delete it and "
                         f"re-run the sweep to redo the evaluation")
    return df


def check_sweep_episodes(df, csv: Path, method: str, settings: Mapping[str, Any], episodes: int) -> None:
    """An evaluation CSV of a sweep's run must hold that sweep's test episodes: ``episodes`` rows,
    episode k run from seed ``eval_seed + k``, by ``method`` (the folder's). One made another way
    (a hand-run `hpamoec evaluate --episodes 50 --seed 0 --out RUN/eval/sim.csv`) would otherwise be
    paired with the other runs' episodes. No check without the sweep's settings (no sweep.json)."""
    import pandas as pd

    if "eval_seed" not in settings:
        return
    if len(df) != int(episodes):
        raise ValueError(f"{csv} holds {len(df)} test episodes, the sweep's are {int(episodes)} (sweep.json); {_REDO}")
    if "seed" in df.columns:
        want = int(settings["eval_seed"]) + df["episode"].astype(int)
        bad = (pd.to_numeric(df["seed"], errors="coerce") != want).to_numpy()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{csv} line {i + 2}: episode {int(df['episode'].iloc[i])} ran seed {df['seed'].iloc[i]}, the "
                             f"sweep's is {int(want.iloc[i])} (eval_seed + episode, sweep.json); {_REDO}")
    if "method" in df.columns and (df["method"].astype(str) != method).any():
        other = df.loc[df["method"].astype(str) != method, "method"].iloc[0]
        raise ValueError(f"{csv} holds episodes of {other!r}, in a {method} run folder; {_REDO}")


def read_episodes(path: Path):
    """A run's episodes.csv (training curves, training returns), checked as :func:`read_table`
    with :data:`EPISODE_RANGES` and :data:`EPISODE_COLUMNS`, rows in step order; a file with a
    header and no episode row is refused (truncated)."""
    df = read_table(path, EPISODE_COLUMNS, EPISODE_RANGES)
    if df.empty:
        raise ValueError(f"{path} holds no episode rows (truncated?); {_REDO}")
    if "collision" not in df.columns and "CR_episode" not in df.columns:
        raise ValueError(f"{path} lacks both 'collision' and 'CR_episode' (the training collision rate); {_REDO}")
    check_steps_in_order(df, path)
    return df


def read_progress(path: Path):
    """A run's progress.csv, checked as :func:`read_table` with :data:`PROGRESS_RANGES` (keys not
    logged at a row's step left empty) and its rows in step order."""
    df = read_table(path, ranges=PROGRESS_RANGES, sparse=True)
    check_steps_in_order(df, path)
    return df


def check_steps_in_order(df, path: Path) -> None:
    """Rows are logged as training runs: ``step`` never decreases (a row of an episode that ended
    earlier cannot follow one that ended later; episodes of several roads may share a step). A
    file whose rows were shuffled or reversed is refused naming the first line out of order."""
    steps = df["step"].to_numpy(float)
    back = np.flatnonzero(np.diff(steps) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise ValueError(f"{path} line {i + 2}: column 'step' = {steps[i]:g} is below the row before it "
                         f"({steps[i - 1]:g}); steps must not decrease (rows reordered or edited?); {_REDO}")


def unfinished_runs(runs: Mapping[str, Mapping[int, Path]], settings: Mapping[str, Any]) -> list[tuple[str, int, str]]:
    """The planned runs of the sweep's settings (sweep.runs_of) that are not finished in the folders
    read: ``(method, seed, phrase)``, e.g. ``("hpa-moec", 4, "hpa-moec seed 4 (training, 15,008 of
    200,000)")``, as `hpamoec status` sees them. Empty without the settings that plan a sweep (a
    folder with no sweep.json). The report leaves these runs out (a verdict is made from finished
    runs only, each with all its tests) and names them rather than dropping them silently."""
    from hpamoec.experiments.status import run_state
    from hpamoec.experiments.sweep import runs_of

    if not all(k in settings for k in ("methods", "seeds", "steps", "scenarios")):
        return []
    out = []
    for method, seed in runs_of(settings):
        run = runs.get(method, {}).get(seed)
        st = run_state(run, method, settings) if run is not None else {"state": "pending"}
        what = {"pending": "not started", "finished": None,
                "training": f"training, {st.get('steps') or 0:,} of {st.get('budget') or 0:,}",
                "testing": f"tests missing: {', '.join(st.get('missing', ()))}"}[st["state"]]
        if what is not None and st.get("damaged"):  # unreadable, not missing: say which files
            what = f"damaged: {', '.join(st['damaged'])}; re-run the sweep to redo them"
        if what is not None:
            out.append((method, seed, f"{method} seed {seed} ({what})"))
    return out


def check_training_logs(runs: Mapping[str, Mapping[int, Path]]) -> dict[str, dict[int, Any]]:
    """Read and check every learning run's episodes.csv and progress.csv (what the figures and the
    training returns use), so a damaged one is refused before the report writes anything; returns
    the progress.csv frames read, ``{method: {seed: DataFrame}}`` (runs without one left out)."""
    progress: dict[str, dict[int, Any]] = {}
    for method, seeds in runs.items():
        for seed, run_dir in seeds.items():
            if (run_dir / "episodes.csv").exists() and method_spec(method).learns:
                read_episodes(run_dir / "episodes.csv")
            if (run_dir / "progress.csv").exists():
                progress.setdefault(method, {})[seed] = read_progress(run_dir / "progress.csv")
    return progress


def _tagged(df, **front):
    """An evaluation CSV's rows with ``front`` columns first (in order), its ``method`` column
    dropped and ``seed`` (the episode's) renamed ``episode_seed``."""
    df = df.drop(columns=["method"], errors="ignore").rename(columns={"seed": "episode_seed"})
    for i, (key, value) in enumerate(front.items()):
        df.insert(i, key, value)
    return df


def load_test_episodes(runs: Mapping[str, Mapping[int, Path]], settings: Mapping[str, Any] | None = None):
    """All per-episode test rows: a DataFrame with ``scenario, method, run_seed`` and the CSV columns;
    each CSV checked against the sweep's ``settings`` (:func:`check_sweep_episodes`)."""
    import pandas as pd

    frames = []
    for method, seeds in runs.items():
        for seed, run_dir in seeds.items():
            for csv in sorted((run_dir / "eval").glob("*.csv")) if (run_dir / "eval").is_dir() else []:
                df = read_eval_csv(csv)
                if settings:
                    check_sweep_episodes(df, csv, method, settings, settings["episodes"])
                frames.append(_tagged(df, scenario=csv.stem, method=method, run_seed=seed))
    if not frames:
        return pd.DataFrame(columns=["scenario", "method", "run_seed", *TABLE_METRICS])
    return pd.concat(frames, ignore_index=True)


def per_seed_metrics(episodes, keys: Sequence[str] = ("scenario", "method", "run_seed")) -> Any:
    """One row per ``keys`` group (default: scenario, method, run_seed): each table metric over
    that group's episodes."""
    import pandas as pd

    rows = []
    for group, g in episodes.groupby(list(keys), sort=False):
        row: dict[str, Any] = {**dict(zip(keys, group)), "episodes": len(g)}
        row["run_seed"] = int(row["run_seed"])
        for key in TABLE_METRICS:
            if key == "CR_step":  # pooled: unsafe episodes per decision step (metrics.aggregate)
                unsafe = np.maximum(g["collision"].to_numpy(float), g["offroad"].to_numpy(float))
                row[key] = 100.0 * unsafe.sum() / max(g["steps"].to_numpy(float).sum(), 1.0)
            else:
                row[key] = float(g[key].mean())
        rows.append(row)
    return pd.DataFrame(rows)


def summarize_seeds(per_seed) -> Any:
    """Long table ``scenario, method, metric, mean, std, seeds`` (std: sample std over seeds, NaN for one)."""
    import pandas as pd

    rows = []
    for (scenario, method), g in per_seed.groupby(["scenario", "method"], sort=False):
        for key in TABLE_METRICS:
            v = g[key].to_numpy(float)
            rows.append({"scenario": scenario, "method": method, "metric": key, "mean": float(v.mean()),
                         "std": float(v.std(ddof=1)) if len(v) > 1 else math.nan, "seeds": len(v)})
    return pd.DataFrame(rows, columns=["scenario", "method", "metric", "mean", "std", "seeds"])


# ---------------------------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------------------------
def _cell(mean: float, std: float, fmt: str, tex: bool) -> str:
    if not math.isfinite(mean):
        return "–"
    s = fmt.format(mean)
    if math.isfinite(std):
        s += (r" $\pm$ " if tex else " ± ") + fmt.format(std)
    return s


def table_rows(summary, scenario: str, group: str) -> list[dict[str, Any]]:
    """Rows of one table: ours for every method present (and the paper's under it where it has one)."""
    _, members = GROUPS[group]
    rows = []
    for method in members:
        sel = summary[(summary["scenario"] == scenario) & (summary["method"] == method)]
        if sel.empty:
            continue
        stats = {r["metric"]: (r["mean"], r["std"]) for _, r in sel.iterrows()}
        rows.append({"method": method, "kind": "ours", "stats": stats, "seeds": int(sel["seeds"].iloc[0])})
        paper = paper_row(scenario, method)
        if paper is not None:
            rows.append({"method": method, "kind": PAPER_LABEL, "stats": {k: (v, math.nan) for k, v in paper.items()},
                         "seeds": None})
    return rows


def _fmt_of(row: Mapping[str, Any], key: str, fmt: str) -> str:
    return "{:.2f}" if row["kind"] == PAPER_LABEL and key == "CR_step" else fmt  # the paper's precision


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    head = ["Method", *[c[1] for c in TABLE_COLUMNS], "seeds"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + [":---:"] * (len(head) - 1)) + "|"]
    for r in rows:
        name = plain_label(r["method"])
        if r["kind"] == PAPER_LABEL:
            name = f"*↳ {name} ({PAPER_LABEL})*"
        cells = [_cell(*r["stats"].get(k, (math.nan, math.nan)), _fmt_of(r, k, fmt), tex=False)
                 for k, _, _, fmt in TABLE_COLUMNS]
        if r["kind"] == PAPER_LABEL:
            cells = [f"*{c}*" if c != "–" else c for c in cells]
        lines.append("| " + " | ".join([name, *cells, str(r["seeds"]) if r["seeds"] else ""]) + " |")
    return "\n".join(lines)


def _seed_text(rows: Sequence[Mapping[str, Any]]) -> str:
    learned = sorted({r["seeds"] for r in rows if r["kind"] == "ours" and method_spec(r["method"]).learns})
    text = (f"{learned[0]} seeds" if len(learned) == 1 else f"{'/'.join(map(str, learned))} seeds") if learned else "seeds"
    if any(not method_spec(r["method"]).learns for r in rows):
        text += " (rule-based: one deterministic run)"
    return text


def latex_table(rows: Sequence[Mapping[str, Any]], caption: str, tex_label: str) -> str:
    cols = "l|" + "c" * len(TABLE_COLUMNS)
    out = [r"\begin{table*}[!tb]", rf"\caption{{{caption}}}", r"\centering", r"\begin{threeparttable}",
           rf"\begin{{tabular}}{{{cols}}}", r"\toprule",
           r"\textbf{Method} & " + " & ".join(c[2] for c in TABLE_COLUMNS) + r" \\", r"\midrule"]
    for i, r in enumerate(rows):
        if r["method"] == "rule" and r["kind"] == "ours" and i > 0:  # the rule-based rows close the table
            out.append(r"\midrule")
        cells = [_cell(*r["stats"].get(k, (math.nan, math.nan)), _fmt_of(r, k, fmt), tex=True)
                 for k, _, _, fmt in TABLE_COLUMNS]
        if r["kind"] == PAPER_LABEL:
            name = rf"\quad\textit{{{PAPER_LABEL}}}"
            cells = [rf"\textit{{{c}}}" if c != "–" else "--" for c in cells]
        else:
            name = short_label(r["method"])
        out.append(f"{name} & " + " & ".join(cells) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", r"\begin{tablenotes}", r"\footnotesize",
            rf"\item[*] Mean $\pm$ sample std over {_seed_text(rows)} of each seed's mean over its test episodes "
            rf"(CR per step pools the episodes). \textit{{{PAPER_LABEL}}}: the published values.",
            r"\end{tablenotes}", r"\end{threeparttable}", rf"\label{{{tex_label}}}", r"\end{table*}"]
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------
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


def _training_curves(runs: Mapping[int, Path]) -> dict[str, list]:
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
    curves = {m: _training_curves(runs[m]) for m in members}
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


# ---------------------------------------------------------------------------------------------
# statistics: intervals over seeds and the paper's claims (experiments/stats.py)
# ---------------------------------------------------------------------------------------------
CI_METRICS = ("AR", "AS", "NL", "NL_crossings", "VS", "VA", "CR_episode")


def interval_table(per_seed) -> Any:
    """Long table ``scenario, method, metric, mean, ci_lo, ci_hi, iqm, seeds, per_seed``: the mean
    over seeds with its 95 % percentile-bootstrap CI and (4+ seeds) the IQM (experiments/stats.py)."""
    import pandas as pd

    from hpamoec.experiments.stats import iqm, mean_ci

    rows = []
    for (scenario, method), g in per_seed.groupby(["scenario", "method"], sort=False):
        g = g.sort_values("run_seed")
        for key in TABLE_METRICS:
            v = g[key].to_numpy(float)
            mean, lo, hi = mean_ci(v)
            rows.append({"scenario": scenario, "method": method, "metric": key, "mean": mean, "ci_lo": lo,
                         "ci_hi": hi, "iqm": iqm(v), "seeds": len(v),
                         "per_seed": " ".join(f"{x:.6g}" for x in v)})
    return pd.DataFrame(rows, columns=["scenario", "method", "metric", "mean", "ci_lo", "ci_hi", "iqm", "seeds",
                                       "per_seed"])


def interval_markdown(intervals, scenario: str) -> str:
    """Methods x :data:`CI_METRICS`, cells ``mean [lo, hi]`` (learning methods with 2+ seeds)."""
    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    df = intervals[intervals["scenario"] == scenario]
    methods = [m for m in METHODS if (df["method"] == m).any() and method_spec(m).learns]
    lines = ["| Method | " + " | ".join(heads[k] for k in CI_METRICS) + " | seeds |",
             "|---|" + ":---:|" * len(CI_METRICS) + ":---:|"]
    for m in methods:
        cells, n = [], 0
        for k in CI_METRICS:
            r = df[(df["method"] == m) & (df["metric"] == k)].iloc[0]
            n = int(r["seeds"])
            ci = f" [{fmt_metric(r['ci_lo'], k)}, {fmt_metric(r['ci_hi'], k)}]" if math.isfinite(r["ci_lo"]) else ""
            cells.append(fmt_metric(r["mean"], k) + ci)
        lines.append(f"| {plain_label(m)} | " + " | ".join(cells) + f" | {n} |")
    return "\n".join(lines)


def training_returns(runs: Mapping[str, Mapping[int, Path]]) -> dict[str, dict[int, float]]:
    """``{method: {seed: mean total reward of its training episodes}}`` (``return_base``; the area
    under the training curve of fig. "train", per episode)."""
    out: dict[str, dict[int, float]] = {}
    for method, seeds in runs.items():
        if not method_spec(method).learns:
            continue
        for seed, run_dir in seeds.items():
            path = run_dir / "episodes.csv"
            if not path.exists():
                continue
            out.setdefault(method, {})[int(seed)] = float(read_episodes(path)["return_base"].mean())
    return out


def claims_for(per_seed, train_ret: Mapping[str, Mapping[int, float]], scenario: str):
    """The paper's claims (experiments/stats.py CLAIMS) on one scenario's per-seed values."""
    from hpamoec.experiments.stats import evaluate_claims

    values: dict[tuple[str, str], dict[int, float]] = {}
    for _, r in per_seed[per_seed["scenario"] == scenario].iterrows():
        for key in TABLE_METRICS:
            values.setdefault((r["method"], key), {})[int(r["run_seed"])] = float(r[key])
    for method, by_seed in train_ret.items():
        values[(method, "train_return")] = dict(by_seed)
    return evaluate_claims(values)


def plain_label(method: str) -> str:
    """:func:`short_label` without TeX (for Markdown)."""
    return short_label(method).replace("$\\mathcal{E}$", "E")


def fmt_metric(x: float, metric: str) -> str:
    """``x`` in ``metric``'s table format ("{:.3f}" for others, e.g. train_return); NaN as "–"."""
    fmt = {k: f for k, _, _, f in TABLE_COLUMNS}.get(metric, "{:.3f}")
    return fmt.format(x) if math.isfinite(x) else "–"


def claims_markdown(comp_rows: Sequence[Mapping[str, Any]], claim_rows: Sequence[Mapping[str, Any]]) -> str:
    """One row per claim that could be tested (verdict, then each comparison's paired difference,
    CI and p-value); the claims that could not be tested at all are listed once, under the table."""
    lines = ["| claim | metric | verdict | paired differences: method − other, mean [95 % CI] (p, paired t) |",
             "|---|---|---|---|"]
    untested = [c for c in claim_rows if c["verdict"] == "not tested"]
    for c in (c for c in claim_rows if c["verdict"] != "not tested"):
        parts = []
        for r in (r for r in comp_rows if r["claim"] == c["claim"]):
            p = f"p = {r['p_paired_t']:.2g}" if math.isfinite(r["p_paired_t"]) else "p –"
            mark = {"supports": "✓", "contradicts": "✗", "inconclusive": "?"}[r["verdict"]]
            parts.append(f"{mark} vs {plain_label(r['other'])}: "
                         f"{fmt_metric(r['delta'], r['metric'])} [{fmt_metric(r['ci_lo'], r['metric'])}, "
                         f"{fmt_metric(r['ci_hi'], r['metric'])}] ({p})")
        unrun = set(c.get("unrun", ()))
        parts += [f"vs {plain_label(m)}: not compared ({'no runs' if m in unrun else 'fewer than 2 shared seeds'})"
                  for m in c.get("missing", ())]
        lines.append(f"| {c['text']} | {c['metric']} | **{c['verdict']}** | {'; '.join(parts) or '–'} |")
    if len(lines) == 2:
        lines = []
    if untested:
        lines += ["", f"Not tested here ({len(untested)} of the paper's {len(claim_rows)} claims: a method they "
                      f"compare has no runs in this report, or fewer than 2 seeds in common): "
                  + "; ".join(c["text"] for c in untested) + "."]
    return "\n".join(lines).strip("\n")


# ---------------------------------------------------------------------------------------------
# test metrics against the training budget (hpamoec sweep --eval-at)
# ---------------------------------------------------------------------------------------------
BUDGET_METRICS = (("AR", "AR"), ("AS", "AS [m/s]"), ("CR_episode", "CR per episode [%]"), ("VA", "VA [m²/s⁴]"))


def load_budget_episodes(settings: Mapping[str, Any], runs: Mapping[str, Mapping[int, Path]]):
    """Test episodes per (method, seed, budget): every ``eval/steps/sim_XXXXXXXX.csv`` (budget
    XXXXXXXX), and for the final budget (sweep.json ``steps``) the first ``eval_at_episodes``
    episodes of ``eval/sim.csv`` (the same seeded episodes; evaluation is batch-invariant,
    docs/experiments.md). The rule driver's rows (budget NaN) are its first N ``sim`` episodes.
    Only the sweep's ``eval_at`` milestones are read; a milestone file of an earlier ``--eval-at``
    is left out, with a note on stderr.
    ``settings``: the sweep's (:func:`discover_sweeps`). Empty when the sweep has no ``eval_at``."""
    import pandas as pd

    from hpamoec.experiments.sweep import STEP_EVAL_DIR, eval_at_episodes

    if not settings.get("eval_at"):
        return pd.DataFrame()
    n, final, planned = eval_at_episodes(settings), int(settings["steps"]), {int(m) for m in settings["eval_at"]}
    frames, stale = [], []
    for method, seeds in runs.items():
        for seed, run_dir in seeds.items():
            parts: list[tuple[float, Any]] = []
            if method_spec(method).learns:
                folder = run_dir / STEP_EVAL_DIR
                for csv in sorted(folder.glob("sim_*.csv")) if folder.is_dir() else []:
                    if not csv.stem[4:].isdigit():
                        continue
                    if int(csv.stem[4:]) in planned:
                        df = read_eval_csv(csv)
                        check_sweep_episodes(df, csv, method, settings, n)
                        parts.append((float(int(csv.stem[4:])), df))
                    else:  # from an earlier --eval-at of the same folder: not this sweep's milestone
                        stale.append(csv)
            has_final = any(b == final for b, _ in parts)  # steps not a multiple of B: the sweep wrote it
            if (run_dir / "eval" / "sim.csv").exists() and not has_final and (parts or not method_spec(method).learns):
                df = read_eval_csv(run_dir / "eval" / "sim.csv")
                parts.append((float(final) if method_spec(method).learns else math.nan,
                              df[df["episode"] < n]))
            frames += [_tagged(df, method=method, run_seed=seed, budget=budget) for budget, df in parts]
    if stale:
        print(f"hpamoec report: note: {len(stale)} milestone evaluation(s) not in the sweep's --eval-at "
              f"{sorted(planned)} are left out of the budget table and the trend ({stale[0]}"
              f"{', ...' if len(stale) > 1 else ''})", file=sys.stderr)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def budget_table(budget_episodes) -> Any:
    """Long table ``method, budget, metric, mean, ci_lo, ci_hi, seeds, episodes`` of the budget episodes."""
    import pandas as pd

    from hpamoec.experiments.stats import mean_ci

    per_seed = per_seed_metrics(budget_episodes.fillna({"budget": -1.0}), keys=("method", "budget", "run_seed"))
    rows = []
    for (method, budget), g in per_seed.groupby(["method", "budget"], sort=False):
        for key in TABLE_METRICS:
            mean, lo, hi = mean_ci(g[key].to_numpy(float))
            rows.append({"method": method, "budget": int(budget) if budget >= 0 else None, "metric": key,
                         "mean": mean, "ci_lo": lo, "ci_hi": hi, "seeds": len(g), "episodes": int(g["episodes"].iloc[0])})
    df = pd.DataFrame(rows)
    df["_order"] = df["method"].map({m: i for i, m in enumerate(METHODS)})
    return df.sort_values(["_order", "budget"], kind="stable").drop(columns="_order").reset_index(drop=True)


def budget_markdown(btab, metrics: Sequence[str] = ("AR", "CR_episode")) -> str:
    """One table per metric: methods x budgets, cells ``mean [lo, hi]`` (the rule driver's one
    evaluation in every column)."""
    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    learned = btab[btab["budget"].notna()]
    budgets = sorted({int(b) for b in learned["budget"]})
    cols = [f"{b / 1000:g}k" if b >= 1000 else f"{b}" for b in budgets]
    blocks = []
    for k in metrics:
        lines = [f"*{heads.get(k, k)}*", "", "| Method | " + " | ".join(cols) + " | seeds |",
                 "|---|" + ":---:|" * len(cols) + ":---:|"]
        for m in [m for m in METHODS if (btab["method"] == m).any()]:
            sel = btab[(btab["method"] == m) & (btab["metric"] == k)]
            cells = []
            for b in budgets:
                r = sel[sel["budget"] == b] if method_spec(m).learns else sel
                if r.empty:
                    cells.append("–")
                    continue
                r = r.iloc[0]
                ci = f" [{fmt_metric(r['ci_lo'], k)}, {fmt_metric(r['ci_hi'], k)}]" if math.isfinite(r["ci_lo"]) else ""
                cells.append(fmt_metric(r["mean"], k) + ci)
            lines.append(f"| {plain_label(m)} | " + " | ".join(cells) + f" | {int(sel['seeds'].max())} |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


LATE_FRACTION = 0.9  # the checkpoint-sensitivity analysis: checkpoints in the last 10 % of training


def late_window_per_seed(budget_episodes, steps: int, fraction: float = LATE_FRACTION) -> Any:
    """Per (method, seed), scenario ``sim``: each table metric averaged over that seed's evaluated
    checkpoints at budgets >= ``fraction * steps`` (each checkpoint's value over its own test
    episodes), with ``checkpoints`` = how many were averaged; the rule driver's one evaluation as
    it is. Empty unless some learning method has 2+ checkpoints in the window (a sweep whose
    ``--eval-at`` reaches into the last 10 % of training)."""
    import pandas as pd

    if not len(budget_episodes):
        return pd.DataFrame()
    eps = budget_episodes.fillna({"budget": -1.0})
    eps = eps[(eps["budget"] < 0) | (eps["budget"] >= fraction * steps)]
    per_ckpt = per_seed_metrics(eps, keys=("method", "budget", "run_seed"))
    if not (per_ckpt[per_ckpt["budget"] >= 0].groupby(["method", "run_seed"]).size() >= 2).any():
        return pd.DataFrame()
    rows = []
    for (method, seed), g in per_ckpt.groupby(["method", "run_seed"], sort=False):
        rows.append({"scenario": "sim", "method": method, "run_seed": int(seed), "checkpoints": len(g),
                     "episodes": int(g["episodes"].sum()), **{k: float(g[k].mean()) for k in TABLE_METRICS}})
    return pd.DataFrame(rows)


# (metric, the direction in which it is better): what "does training help?" is asked of
TREND_METRICS = (("AR", "higher"), ("AS", "higher"), ("CR_episode", "lower"))
TREND_WORDS = {"supports": "improves", "contradicts": "worsens", "inconclusive": "inconclusive"}


def trend_rows(budget_episodes) -> list[dict[str, Any]]:
    """Does training help? For each learning method with 2+ evaluated budgets and each metric of
    :data:`TREND_METRICS` (scenario ``sim``): the paired-by-seed difference final budget − first
    milestone, both on the same first ``eval_at_episodes`` test episodes (:func:`load_budget_episodes`),
    with its Student-t 95 % CI and paired-t p (stats.paired_difference). ``verdict``: *improves* when
    the CI lies on the metric's better side of 0, *worsens* on the other, else *inconclusive*."""
    from hpamoec.experiments.stats import comparison_verdict, paired_difference

    learned = budget_episodes[budget_episodes["budget"].notna()] if len(budget_episodes) else budget_episodes
    if not len(learned):  # none, or only the rule driver's one evaluation
        return []
    per = per_seed_metrics(learned, keys=("method", "budget", "run_seed"))
    rows = []
    for method in [m for m in METHODS if (per["method"] == m).any()]:
        g = per[per["method"] == method]
        budgets = sorted(g["budget"].unique())
        if len(budgets) < 2:
            continue
        first, last = g[g["budget"] == budgets[0]], g[g["budget"] == budgets[-1]]
        for metric, better in TREND_METRICS:
            a = dict(zip(last["run_seed"].astype(int), last[metric].astype(float)))
            b = dict(zip(first["run_seed"].astype(int), first[metric].astype(float)))
            r = paired_difference(a, b)
            rows.append({"method": method, "metric": metric, "first": int(budgets[0]), "final": int(budgets[-1]),
                         "mean_first": float(np.mean([b[s] for s in r["seeds"]])) if r["seeds"] else math.nan,
                         "mean_final": float(np.mean([a[s] for s in r["seeds"]])) if r["seeds"] else math.nan,
                         "delta": r["delta"], "ci_lo": r["lo"], "ci_hi": r["hi"], "p_paired_t": r["p"],
                         "seeds": len(r["seeds"]),
                         "verdict": TREND_WORDS[comparison_verdict(r["lo"], r["hi"], better)]})
    return rows


def trend_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """One row per method: first milestone -> final budget, then per metric the mean paired difference
    final − first [95 % CI] and its verdict."""
    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    lines = ["| Method | budgets | " + " | ".join(f"{heads[m]}: final − first [95 % CI]" for m, _ in TREND_METRICS)
             + " | seeds |", "|---|---|" + "---|" * len(TREND_METRICS) + ":---:|"]
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = {r["metric"]: r for r in rows if r["method"] == method}
        r0 = next(iter(mine.values()))
        cells = []
        for metric, _ in TREND_METRICS:
            r = mine[metric]
            ci = (f" [{fmt_metric(r['ci_lo'], metric)}, {fmt_metric(r['ci_hi'], metric)}]"
                  if math.isfinite(r["ci_lo"]) else "")
            cells.append(f"{fmt_metric(r['delta'], metric)}{ci} {r['verdict']}")
        budgets = f"{r0['first'] / 1000:g}k → {r0['final'] / 1000:g}k" if r0["first"] >= 1000 else f"{r0['first']} → {r0['final']}"
        lines.append(f"| {plain_label(method)} | {budgets} | " + " | ".join(cells) + f" | {r0['seeds']} |")
    return "\n".join(lines)


def health_rows(progress: Mapping[str, Mapping[int, Any]], fraction: float = LATE_FRACTION) -> list[dict[str, Any]]:
    """The training-health signals (``health/*`` of progress.csv; docs/agent.md, "Training health")
    at the end of training: per learning method, seed and signal, the mean over the progress rows
    that logged it at steps >= ``fraction`` x the run's last logged step (one row moves with the
    newest 256 replay rows; the last 10 % is the window of the checkpoint-sensitivity table).
    ``progress``: the runs' progress.csv frames, as :func:`check_training_logs` returns them.
    A run whose progress.csv has no ``health/*`` column (trained before the signals were logged)
    and a signal a method does not have (NaN: DQN's actor, SAC-C's options) give no row."""
    rows = []
    for method in [m for m in METHODS if m in progress and method_spec(m).learns]:
        for seed, df in sorted(progress[method].items()):
            for key, _, _ in HEALTH_SIGNALS:
                col = f"health/{key}"
                if col not in df:
                    continue
                logged = df.dropna(subset=[col])
                if not len(logged):
                    continue
                last = float(logged["step"].max())
                late = logged[logged["step"] >= fraction * last]
                rows.append({"method": method, "run_seed": int(seed), "signal": key, "value": float(late[col].mean()),
                             "rows": len(late), "from_step": int(late["step"].min()), "to_step": int(last)})
    return rows


def health_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """One row per method: each signal's mean over seeds [min, max over seeds] (shares in %), and
    the seeds that logged them."""
    heads = " | ".join(h for _, h, _ in HEALTH_SIGNALS)
    lines = [f"| Method | {heads} | seeds |", "|---|" + ":---:|" * len(HEALTH_SIGNALS) + "---|"]
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        cells = []
        for key, _, kind in HEALTH_SIGNALS:
            v = np.array([r["value"] for r in mine if r["signal"] == key]) * (100.0 if kind == "share" else 1.0)
            fmt = "{:.1f}" if kind == "share" else "{:.3f}"
            cells.append("–" if not len(v) else fmt.format(v.mean()) + (
                f" [{fmt.format(v.min())}, {fmt.format(v.max())}]" if len(v) > 1 else ""))
        seeds = sorted({r["run_seed"] for r in mine})
        lines.append(f"| {plain_label(method)} | " + " | ".join(cells) + f" | {len(seeds)}: {','.join(map(str, seeds))} |")
    return "\n".join(lines)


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


# ---------------------------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------------------------
def make_report(runs_dirs: str | Path | Sequence[str | Path], out: str | Path | None = None,
                figures: bool = True) -> dict[str, Any]:
    """Write every table and figure of one sweep folder, or of several that ran the same sweep
    (:func:`discover_sweeps`; then ``out`` is required); returns ``{"files": [...], "summary":
    DataFrame, ...}``."""
    import pandas as pd

    from hpamoec.experiments.sweep import runs_of
    from hpamoec.utils.io import atomic_write_json, atomic_write_text

    dirs = [Path(runs_dirs)] if isinstance(runs_dirs, (str, Path)) else [Path(d) for d in runs_dirs]
    if out is None and len(dirs) > 1:
        raise ValueError("a report of several sweep folders needs --out (the default, RUNS_DIR/report, "
                         "is one folder's)")
    out = Path(out) if out is not None else dirs[0] / "report"
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; the report writes a folder of tables and figures")
    runs, settings = discover_sweeps(dirs)
    title = " + ".join(f"`{d}`" for d in dirs)
    if not runs:
        raise FileNotFoundError(f"{dirs[0] if len(dirs) == 1 else ' + '.join(map(str, dirs))} holds no <method>/seed<S> run folders "
                                f"(methods: {', '.join(METHODS)})")
    left_out = unfinished_runs(runs, settings)
    unfinished = [phrase for _, _, phrase in left_out]
    if not settings:
        print(f"hpamoec report: note: {dirs[0]} has no sweep.json: its runs are reported as they are, not checked "
              f"to be finished nor their tests to be the same episodes", file=sys.stderr)
    if left_out:
        drop = {(m, s) for m, s, _ in left_out}
        runs = {m: kept for m, seeds in runs.items() if (kept := {s: d for s, d in seeds.items() if (m, s) not in drop})}
        print(f"hpamoec report: note: {len(unfinished)} of the sweep's {len(runs_of(settings))} runs are not finished and "
              f"are left out of the tables and claims: {'; '.join(unfinished[:4])}{'; ...' if len(unfinished) > 4 else ''} "
              f"(all in report.md; `hpamoec status RUNS_DIR`)", file=sys.stderr)
        if not runs:
            raise ValueError(f"{' + '.join(map(str, dirs))} holds no finished run yet (`hpamoec status` shows where each stands); "
                             f"a report is made from finished runs")
    episodes = load_test_episodes(runs, settings)
    progress = check_training_logs(runs)  # every input is read and checked before the first file is written
    budget_episodes = load_budget_episodes(settings, runs) if len(episodes) else None
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = [atomic_write_json(out / SETTINGS_FILE, {"sweeps": [str(d) for d in dirs], **settings,
                                                                 "unfinished": unfinished})]
    per_seed = per_seed_metrics(episodes) if len(episodes) else None
    summary = summarize_seeds(per_seed) if per_seed is not None else None
    md = [f"# Report of {title}", "",
          "Cells: mean ± sample std over seeds of each seed's value over its test episodes (CR per step "
          "pools the episodes); rows *↳ paper*: the paper's published values (one policy, 200 episodes). "
          "Generated by `hpamoec report`.", ""]
    if unfinished:
        md += [f"**Not finished, so left out of every table and claim below** ({len(unfinished)} of the sweep's "
               f"{len(runs_of(settings))} runs): " + "; ".join(unfinished) + ".", ""]
    scenarios = [s for s in REPORT_SCENARIOS if summary is not None and (summary["scenario"] == s).any()]
    if summary is not None:
        files.append(atomic_write_text(out / "summary.csv", summary.to_csv(index=False)))
        files.append(atomic_write_text(out / "per_seed.csv", per_seed.to_csv(index=False)))
    for scenario in scenarios:
        for group, (title, _) in GROUPS.items():
            rows = table_rows(summary, scenario, group)
            if not any(r["kind"] == "ours" and method_spec(r["method"]).learns for r in rows):
                continue
            caption = f"{title}: {SCENARIO_TITLES.get(scenario, scenario)}"
            mtab = markdown_table(rows)
            tex_label = PAPER_TABLES.get((scenario, group), f"table:{scenario} {group}")
            files.append(atomic_write_text(out / f"table_{scenario}_{group}.md", f"**{caption}**\n\n{mtab}\n"))
            files.append(atomic_write_text(out / f"table_{scenario}_{group}.tex", latex_table(rows, caption, tex_label)))
            md += [f"## {caption}", "", mtab, ""]
    btab = None
    if per_seed is not None:
        intervals = interval_table(per_seed)
        files.append(atomic_write_text(out / "intervals.csv", intervals.to_csv(index=False)))
        train_ret = training_returns(runs)
        comparisons = []
        for scenario in scenarios:
            comp, claims = claims_for(per_seed, train_ret, scenario)
            comparisons += [{"scenario": scenario, **r} for r in comp]
            text = (f"**Intervals: {SCENARIO_TITLES.get(scenario, scenario)}** (mean over seeds [95 % percentile-"
                    f"bootstrap CI]; experiments/stats.py)\n\n{interval_markdown(intervals, scenario)}\n\n"
                    f"**The paper's claims: {SCENARIO_TITLES.get(scenario, scenario)}** (paired by seed; ✓ the CI "
                    f"lies on the claimed side of 0, ✗ on the other, ? it contains 0; train_return is the "
                    f"training curve's mean, the same in every scenario)\n\n{claims_markdown(comp, claims)}\n")
            files.append(atomic_write_text(out / f"claims_{scenario}.md", text))
            md += [f"## Intervals and claims: {SCENARIO_TITLES.get(scenario, scenario)}", "", text]
        if scenarios:  # with its header even when no comparison could be made (a sweep of one method):
            # `hpamoec compare` then says no claim was tested and still pairs the metrics seed by seed
            from hpamoec.experiments.stats import COMPARISON_FIELDS

            claims_df = pd.DataFrame(comparisons) if comparisons else pd.DataFrame(columns=["scenario", *COMPARISON_FIELDS])
            files.append(atomic_write_text(out / "claims.csv", claims_df.to_csv(index=False)))
        if len(budget_episodes):
            btab = budget_table(budget_episodes)
            files.append(atomic_write_text(out / "budget.csv", btab.to_csv(index=False)))
            text = (f"**Test with rule-based SVs against the training budget** ({int(btab['episodes'].max())} "
                    f"test episodes per point, mean over seeds [95 % bootstrap CI])\n\n{budget_markdown(btab)}\n")
            files.append(atomic_write_text(out / "table_budget.md", text))
            md += ["## Test metrics against the training budget", "", text]
            trend = trend_rows(budget_episodes)
            if trend:
                text = (f"**Does training help?** (test with rule-based SVs, the {int(btab['episodes'].max())} "
                        f"test episodes of each point; per seed the final budget's value minus the first "
                        f"milestone's, then the mean over seeds [95 % paired-t CI]; *improves* / *worsens*: the "
                        f"CI lies on the metric's better / worse side of 0)\n\n{trend_markdown(trend)}\n")
                _write_section(out, "trend", trend, text, "Does training help? First milestone against the final budget",
                               files, md)
            late = late_window_per_seed(budget_episodes, int(settings["steps"]))
            if len(late):
                comp, claims = claims_for(late, train_ret, "sim")
                files.append(atomic_write_text(out / "late_per_seed.csv", late.to_csv(index=False)))
                files.append(atomic_write_text(out / "claims_late.csv", pd.DataFrame(comp).to_csv(index=False)))
                n = sorted({int(c) for c in late.loc[late["method"].map(lambda m: method_spec(m).learns),
                                                     "checkpoints"]})
                text = (f"**Checkpoint sensitivity: the last {100 * (1 - LATE_FRACTION):g} % of training** (test with "
                        f"rule-based SVs; each seed's metrics averaged over its {'/'.join(map(str, n))} step "
                        f"checkpoints at or after {LATE_FRACTION * 100:g} % of the budget, each on its own "
                        f"{int(btab['episodes'].max())} test episodes; then as the claims above: mean over seeds "
                        f"[95 % bootstrap CI], and the paper's claims paired by seed)\n\n"
                        f"{interval_markdown(interval_table(late), 'sim')}\n\n{claims_markdown(comp, claims)}\n")
                files.append(atomic_write_text(out / "claims_late_sim.md", text))
                md += [f"## Checkpoint sensitivity: the last {100 * (1 - LATE_FRACTION):g} % of training", "", text]
    health = health_rows(progress)
    if health:
        text = (f"**Training health at the end of training** (progress.csv `health/*` on the newest 256 replay rows, "
                f"docs/agent.md \"Training health\"; per seed the mean over its rows in the last "
                f"{100 * (1 - LATE_FRACTION):g} % of training, then the mean over seeds [min, max over seeds]; – : not "
                f"logged for that method; runs trained before the signals existed are not in it)\n\n"
                f"{health_markdown(health)}\n")
        _write_section(out, "health", health, text, "Training health", files, md)
    if figures:
        figs: list[tuple[str, Path | None]] = []
        if btab is not None:
            for group in GROUPS:
                figs.append((f"Budget, {group}", figure_budget(btab, group, out / f"fig_budget_{group}.png")))
        for group in GROUPS:
            figs.append((f"Training, {group}", figure_training(runs, group, out / f"fig_train_{group}.png")))
        for scenario in scenarios:
            for group in GROUPS:
                figs.append((f"Test metrics, {scenario}, {group}",
                             figure_test_boxes(episodes, scenario, group, out / f"fig_test_{scenario}_{group}.png")))
        figs.append(("Epistemic uncertainty", figure_eu(runs, out / "fig_eu.png")))
        if "hpa-moec" in runs:
            figs.append(("HPA-MoEC's uncertainty branch", figure_exploration(runs["hpa-moec"], out / "fig_exploration.png")))
        md += ["## Figures", ""]
        for title, p in figs:
            if p is not None:
                files.append(p)
                md += [f"### {title}", "", f"![{title}]({p.name})", ""]
    missing = [m for m in METHODS if m not in runs]
    if missing:
        md += [f"Methods not in this sweep: {', '.join(missing)}.", ""]
    files.append(atomic_write_text(out / "report.md", "\n".join(md)))
    stale = sorted(n for n in report_file_names() - {Path(f).name for f in files} if (out / n).is_file())
    for name in stale:  # an earlier report's file this one did not write: its numbers are not these
        (out / name).unlink()
    if stale:
        print(f"hpamoec report: note: removed {len(stale)} file(s) of an earlier report in {out} that this one does "
              f"not write ({', '.join(stale[:4])}{', ...' if len(stale) > 4 else ''})", file=sys.stderr)
    return {"files": files, "summary": summary, "per_seed": per_seed, "episodes": episodes, "out": out}


def _write_section(out: Path, stem: str, rows: Sequence[Mapping[str, Any]], text: str, heading: str,
                   files: list[Path], md: list[str]) -> None:
    """``rows`` to ``out/<stem>.csv``, ``text`` to ``out/<stem>.md`` and under ``heading`` in report.md."""
    import pandas as pd

    from hpamoec.utils.io import atomic_write_text

    files.append(atomic_write_text(out / f"{stem}.csv", pd.DataFrame(rows).to_csv(index=False)))
    files.append(atomic_write_text(out / f"{stem}.md", text))
    md += [f"## {heading}", "", text]


def report_file_names() -> set[str]:
    """Every file name :func:`make_report` can write. A re-run into the same folder removes those of
    them it did not write this time (say ``--no-figures``, or a scenario gone from the sweep), so the
    folder never mixes two reports; files of other names (notes of one's own) are left alone."""
    names = {SETTINGS_FILE, "summary.csv", "per_seed.csv", "intervals.csv", "claims.csv", "budget.csv",
             "table_budget.md", "trend.csv", "trend.md", "late_per_seed.csv", "claims_late.csv",
             "claims_late_sim.md", "health.csv", "health.md", "report.md", "fig_eu.png", "fig_exploration.png"}
    for group in GROUPS:
        names |= {f"fig_budget_{group}.png", f"fig_train_{group}.png"}
        for scenario in REPORT_SCENARIOS:
            names |= {f"table_{scenario}_{group}.md", f"table_{scenario}_{group}.tex", f"fig_test_{scenario}_{group}.png"}
    return names | {f"claims_{scenario}.md" for scenario in REPORT_SCENARIOS}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs_dirs", metavar="RUNS_DIR", nargs="+",
                   help="a sweep folder (hpamoec sweep --out), or several that ran the same sweep with other "
                        "seeds or methods (their settings are checked), reported as one")
    p.add_argument("--out", default=None, help="report folder (default: RUNS_DIR/report; required with several)")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")


def run(args: argparse.Namespace) -> int:
    res = make_report(args.runs_dirs, args.out, figures=not args.no_figures)
    for f in res["files"]:
        print(f"wrote {f}")
    if res["summary"] is None:
        print("no evaluation CSVs found (<method>/seed<S>/eval/<scenario>.csv): tables are empty", file=sys.stderr)
    return 0
