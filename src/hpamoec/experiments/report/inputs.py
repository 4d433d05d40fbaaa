"""Finding a sweep's runs and reading their files for the report, each file checked whole: a
damaged or edited one is a one-line ValueError naming the file (and the line, column and rule of
its first bad cell; docs/experiments.md, "Where errors go"), never dropped silently.
``hpamoec compare``, ``export`` and ``diagnose`` read runs and tables with the same functions."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.experiments.report.health import HEALTH_RANGES
from hpamoec.experiments.report.tables import TABLE_METRICS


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
    from hpamoec.experiments.runs import SWEEP_FILE, comparable_diff, load_settings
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
# envs/actions.py LANE_EVENTS, spelt here so that the report imports no simulator (tests/experiments/
# test_report_inputs.py checks that the two agree)
LANE_EVENT_KEYS = ("requests", "offroad_requests", "completed", "aborted")
PROGRESS_RANGES = {"step": (0, math.inf, "a step"), "train/varsigma": (0, math.inf, "a weight >= 0"),
                   "train/explore_share": (0, 1, "a share"), "train/guard_veto_share": (0, 1, "a share"),
                   **{k: (0, math.inf, "a variance") for k in ("train/sigma2_e", "train/sigma2_e_o0",
                                                             "train/sigma2_e_o1", "train/sigma2_e_o2")},
                   **HEALTH_RANGES,  # the training-health signals (report/health.py)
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
    from hpamoec.experiments.runs import runs_of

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


def load_budget_episodes(settings: Mapping[str, Any], runs: Mapping[str, Mapping[int, Path]]):
    """Test episodes per (method, seed, budget): every ``eval/steps/sim_XXXXXXXX.csv`` (budget
    XXXXXXXX), and for the final budget (sweep.json ``steps``) the first ``eval_at_episodes``
    episodes of ``eval/sim.csv`` (the same seeded episodes; evaluation is batch-invariant,
    docs/experiments.md). The rule driver's rows (budget NaN) are its first N ``sim`` episodes.
    Only the sweep's ``eval_at`` milestones are read; a milestone file of an earlier ``--eval-at``
    is left out, with a note on stderr.
    ``settings``: the sweep's (:func:`discover_sweeps`). Empty when the sweep has no ``eval_at``."""
    import pandas as pd

    from hpamoec.experiments.runs import STEP_EVAL_DIR, eval_at_episodes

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
