"""Run folders shared by every method (HPA-MoEC and the SB3 baselines); docs/architecture.md.

```
RUN_DIR/
  config.json        resolved config (method, env, agent)
  progress.csv       one row per log interval (train/..., objective/..., eval/... keys)
  episodes.csv       one row per finished training episode
  tb/                TensorBoard events (same keys as progress.csv)
  checkpoints/       latest.pt (atomic) and step_XXXXXXXX.pt
  .hpamoec-run       marker: this is an hpamoec run folder
  .hpamoec.lock      the lock its one writer holds
```

CSV files keep one header; when a new key appears the file is rewritten (atomically) with the
widened header, so columns never shift. On resume from step S, rows with ``step > S`` (written
after the checkpoint by the interrupted run) and a partial last line are dropped, and TensorBoard
purges events after S. latest.pt records how many data rows each log held when it was written
(``RunLogger.record``); a resume whose logs hold other counts up to S is refused
(:func:`check_log_rows`), and so is a config.json whose agent or train settings differ from the
checkpoint's (:func:`check_run_settings`).

Ownership (docs/experiments.md, "Run folders are owned"): :func:`claim_run_dir` is how every
writer takes a run folder, and :class:`RunLogger` takes it on creation and gives it back on
``close``. A claim

- refuses a path that is a file, and a non-empty folder without the marker file ``.hpamoec-run``
  (someone else's folder; an older run folder holding a readable ``checkpoints/latest.pt`` is
  adopted and marked);
- holds an exclusive lock on ``.hpamoec.lock`` (filelock) until released, so a second process
  writing the same folder fails at once; claims within one process nest;
- for a fresh start (no checkpoint to resume from), refuses a folder that holds a checkpoint or
  the logs of a run that died before its first checkpoint, unless ``overwrite`` clears them.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

from hpamoec.utils.io import atomic_torch_save, atomic_write, merge_json, read_torch_header

#: Test hook (docs/experiments.md, "Resumability"): when this environment variable holds a step S,
#: the process SIGKILLs itself right after writing the first checkpoint at a step >= S -- a
#: ``kill -9`` at a reproducible point, for the resume tests.
KILL_AFTER_CHECKPOINT = "HPAMOEC_TEST_KILL_AFTER_CHECKPOINT"


def _kill_after_checkpoint(step: int) -> None:
    at = os.environ.get(KILL_AFTER_CHECKPOINT)
    if at and int(step) >= int(at):
        import signal

        os.kill(os.getpid(), signal.SIGKILL)


RUN_MARKER = ".hpamoec-run"  # JSON {"hpamoec": "run folder", "created": ...}: this folder is ours
LOCK_FILE = ".hpamoec.lock"  # held (filelock) by the one process writing the folder
# what a run writes (cleared by --overwrite); other files (the sweep's train.log, the user's notes) stay
RUN_OUTPUTS = ("config.json", "progress.csv", "episodes.csv", "tb", "checkpoints", "done.json", "eval")
STALE_LOGS = ("progress.csv", "episodes.csv", "tb")
_BOOKKEEPING = {RUN_MARKER, LOCK_FILE}
_HELD: dict[str, list[Any]] = {}  # resolved run folder -> [FileLock, claims in this process]
_HELD_LOCK = threading.Lock()


def is_marked(run_dir: str | os.PathLike) -> bool:
    return (Path(run_dir) / RUN_MARKER).is_file()


def _adoptable(run_dir: Path) -> bool:
    """A folder written before markers existed: it holds a checkpoint with an hpamoec header."""
    latest = run_dir / "checkpoints" / "latest.pt"
    if not latest.is_file():
        return False
    try:
        return bool(read_checkpoint_header(latest).get("format"))
    except (ValueError, OSError):
        return False


def mark_run_dir(run_dir: str | os.PathLike) -> Path:
    """Create ``run_dir`` (or check it) and write its marker; ValueError for a file or a foreign
    non-empty folder (one line naming the folder and the rule)."""
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise ValueError(f"--out {run_dir} is a file, not a folder; give a run folder path")
    outer = next((p for p in Path(os.path.abspath(run_dir)).parents if is_marked(p)), None)
    if outer is not None:
        raise ValueError(f"--out {run_dir} is inside the run folder {outer} (it holds {RUN_MARKER}); a run folder "
                         f"cannot hold another run: choose an --out outside it")
    if run_dir.is_dir() and not is_marked(run_dir):
        others = sorted(p.name for p in run_dir.iterdir() if p.name not in _BOOKKEEPING)
        if others and not _adoptable(run_dir):
            shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
            raise ValueError(f"{run_dir} is not an hpamoec run folder (no {RUN_MARKER} marker) and is not empty "
                             f"({shown}); refusing to write into it: choose another --out")
    run_dir.mkdir(parents=True, exist_ok=True)
    if not is_marked(run_dir):
        from hpamoec.utils.io import atomic_write_json

        atomic_write_json(run_dir / RUN_MARKER, {"hpamoec": "run folder", "created": time.strftime("%Y-%m-%dT%H:%M:%S")})
    return run_dir


def clear_run_outputs(run_dir: str | os.PathLike) -> list[str]:
    """Remove what a run wrote (:data:`RUN_OUTPUTS`); returns the names removed."""
    run_dir, gone = Path(run_dir), []
    for name in RUN_OUTPUTS:
        p = run_dir / name
        if p.is_dir():
            shutil.rmtree(p)
            gone.append(name)
        elif p.exists():
            p.unlink()
            gone.append(name)
    return gone


def _acquire(run_dir: Path) -> None:
    from filelock import FileLock, Timeout

    key = str(run_dir.resolve())
    with _HELD_LOCK:
        held = _HELD.get(key)
        if held is not None:
            held[1] += 1
            return
        lock = FileLock(str(run_dir / LOCK_FILE), timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise ValueError(f"{run_dir} is in use by another hpamoec process (it holds {run_dir / LOCK_FILE}); "
                             f"wait for it to finish or choose another --out") from None
        _HELD[key] = [lock, 1]


def release_run_dir(run_dir: str | os.PathLike) -> None:
    key = str(Path(run_dir).resolve())
    with _HELD_LOCK:
        held = _HELD.get(key)
        if held is None:
            return
        held[1] -= 1
        if held[1] <= 0:
            held[0].release()
            del _HELD[key]


def holds_run_dir(run_dir: str | os.PathLike) -> bool:
    """Whether this process holds a claim on ``run_dir``."""
    return str(Path(run_dir).resolve()) in _HELD


def acquire_run_dir(run_dir: str | os.PathLike, fresh: bool = False, overwrite: bool = False) -> Path:
    """Claim ``run_dir`` (see the module doc); pair with :func:`release_run_dir`.

    ``fresh``: the caller starts a new run (step 0) here, so a checkpoint or stale logs are refused
    unless ``overwrite`` clears them.
    """
    run_dir = mark_run_dir(run_dir)
    _acquire(run_dir)
    try:
        remove_stale_temps(run_dir)
        if fresh:
            found = [n for n in ("checkpoints/latest.pt", *STALE_LOGS) if (run_dir / n).exists()]
            if overwrite:
                clear_run_outputs(run_dir)
            elif "checkpoints/latest.pt" in found:
                raise ValueError(f"{run_dir} already holds a run (checkpoints/latest.pt); continue it with "
                                 f"`hpamoec train --resume --out {run_dir}`, or start over with --overwrite")
            elif found:
                raise ValueError(f"{run_dir} holds logs of a run that stopped before its first checkpoint "
                                 f"({', '.join(found)}); start over with --overwrite (clears them) or choose "
                                 f"another --out")
    except BaseException:
        release_run_dir(run_dir)
        raise
    return run_dir


def remove_stale_temps(run_dir: Path) -> list[Path]:
    """Delete the temp files of atomic writes (``.NAME.*.tmp``, utils/io.py) that a killed writer
    left: any in checkpoints/, and those of the run's own files (:data:`RUN_OUTPUTS`) in ``run_dir``.
    Only the claim's holder writes these, and it is the caller, so none is live."""
    ours = [p for name in RUN_OUTPUTS for p in run_dir.glob(f".{name}.*.tmp")]
    ckpts = list((run_dir / "checkpoints").glob(".*.tmp")) if (run_dir / "checkpoints").is_dir() else []
    stale = [p for p in ours + ckpts if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


@contextlib.contextmanager
def claim_run_dir(run_dir: str | os.PathLike, fresh: bool = False, overwrite: bool = False) -> Iterator[Path]:
    """``with claim_run_dir(path, fresh=...)``: :func:`acquire_run_dir` ... :func:`release_run_dir`."""
    run_dir = acquire_run_dir(run_dir, fresh=fresh, overwrite=overwrite)
    try:
        yield run_dir
    finally:
        release_run_dir(run_dir)


class CsvTable:
    """An append-only CSV whose header grows with new keys; the first column is ``step``.

    ``rows``: the data rows it holds. Opening a file drops a partial last line (a writer killed
    mid-row; nothing is ever appended to it) and, with ``truncate_after_step`` S, the rows with
    ``step > S``.
    """

    def __init__(self, path: Path, truncate_after_step: int | None = None):
        self.path = Path(path)
        self.header: list[str] = []
        self.rows = 0
        if self.path.exists():
            self.header, rows, partial = read_log_rows(self.path)
            kept = rows
            if truncate_after_step is not None:
                kept = [r for r in rows if _as_float(r.get("step")) <= truncate_after_step]
            if partial or len(kept) != len(rows):
                self._rewrite(kept)
            self.rows = len(kept)

    def _rewrite(self, rows: list[Mapping[str, Any]]) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.header, restval="")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write(self.path, lambda fh: fh.write(buf.getvalue()), mode="w")
        self.rows = len(rows)

    def append(self, row: Mapping[str, Any]) -> None:
        row = {k: _fmt(v) for k, v in row.items()}
        new = [k for k in row if k not in self.header]
        if new or not self.path.exists():
            old = read_log_rows(self.path)[1] if self.path.exists() else []
            self.header = (["step"] if "step" not in self.header else []) + self.header
            self.header += [k for k in new if k not in self.header]
            self._rewrite([*old, row])
            return
        with open(self.path, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=self.header, restval="").writerow(row)
        self.rows += 1


def read_log_rows(path: Path) -> tuple[list[str], list[dict[str, str]], bool]:
    """``(header, complete data rows, whether a partial last line was left out)`` of a log CSV;
    a file that is not UTF-8 text is a one-line ValueError naming it."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            text = fh.read()
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is damaged: not UTF-8 text ({exc.reason} at byte {exc.start}); restore it or "
                         f"start over with --overwrite") from None
    partial = bool(text) and not text.endswith("\n")
    if partial:
        text = text[:text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text, newline=""))
    rows = list(reader)
    return list(reader.fieldnames or []), rows, partial


LOG_FILES = ("progress.csv", "episodes.csv")


def check_log_rows(run_dir: str | os.PathLike, step: int, recorded: Mapping[str, int], checkpoint: Any) -> None:
    """Refuse to resume from ``checkpoint`` (at ``step``) when a log no longer holds the rows it
    held when the checkpoint was written (``recorded``: data rows per file): a ValueError naming
    the file and both counts. Rows past ``step`` (written after the checkpoint) and a partial last
    line among them do not count; a resume drops them."""
    run_dir = Path(run_dir)
    for name in LOG_FILES:
        want = int(recorded.get(name, 0))
        path = run_dir / name
        if not path.is_file() or path.stat().st_size == 0:
            if want:
                state = "missing" if not path.exists() else "empty"
                raise ValueError(f"{path} is {state}, but {checkpoint} was written when it held {want} rows; the "
                                 f"run's log is lost: restore the file, or start over with --overwrite")
            continue
        _, rows, partial = read_log_rows(path)
        have = sum(1 for r in rows if _as_float(r.get("step")) <= step)
        if have != want:
            cut = "; its last line is cut" if partial and have < want else ""
            raise ValueError(f"{path} holds {have} rows up to step {step}, but {checkpoint} was written when it held "
                             f"{want}{cut}; the log was damaged or edited and a resume would not continue it: "
                             f"restore the file, or start over with --overwrite")


def _as_float(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.inf


def _fmt(v: Any) -> Any:
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float):
        return repr(v)
    return v


class RunLogger:
    """Writes config.json, progress.csv, episodes.csv, TensorBoard events and checkpoints.

    ``resume_step``: continue an existing run folder from that step (see module doc); None starts
    a fresh run, refused in a folder with a checkpoint or stale logs unless ``overwrite``
    (``fresh_check=False``: a writer that replaces its checkpoint whole, e.g. the rule driver).
    The logger claims the folder (lock and marker) until :meth:`close`.
    """

    def __init__(self, run_dir: str | os.PathLike, resume_step: int | None = None, tensorboard: bool = True,
                 overwrite: bool = False, fresh_check: bool = True, log_rows: Mapping[str, int] | None = None):
        self.run_dir = acquire_run_dir(run_dir, fresh=resume_step is None and fresh_check, overwrite=overwrite)
        self._claimed = True
        try:
            if resume_step is not None and log_rows is not None:  # before either log is truncated
                check_log_rows(self.run_dir, resume_step, log_rows, self.run_dir / "checkpoints" / "latest.pt")
            self.ckpt_dir = self.run_dir / "checkpoints"
            self.ckpt_dir.mkdir(parents=True, exist_ok=True)
            self.progress = CsvTable(self.run_dir / "progress.csv", resume_step)
            self.episodes = CsvTable(self.run_dir / "episodes.csv", resume_step)
            self._tb = None
            if tensorboard:
                from torch.utils.tensorboard import SummaryWriter

                self._tb = SummaryWriter(str(self.run_dir / "tb"), purge_step=resume_step)
        except BaseException:
            self.close()
            raise

    def write_config(self, config: Mapping[str, Any]) -> None:
        """Merge ``config``'s top-level keys into config.json (keys written by others, e.g. the
        train command's env config, survive an agent's write at the start of ``learn``)."""
        merge_json(self.run_dir / "config.json", dict(config))

    def log(self, step: int, scalars: Mapping[str, float]) -> None:
        """One progress.csv row and the same keys in TensorBoard."""
        self.progress.append({"step": int(step), **scalars})
        if self._tb is not None:
            for key, value in scalars.items():
                if isinstance(value, (int, float)) and math.isfinite(float(value)):
                    self._tb.add_scalar(key, float(value), int(step))

    def log_episode(self, step: int, row: Mapping[str, Any]) -> None:
        self.episodes.append({"step": int(step), **row})

    def save_checkpoint(self, state: Mapping[str, Any], step: int, step_state: Mapping[str, Any] | None = None) -> Path:
        """``latest.pt`` (atomic) and, if ``step_state`` is given, ``step_XXXXXXXX.pt``. latest.pt
        also records the run folder as it is now (``run_record``): the data rows of progress.csv
        and episodes.csv, and config.json's ``train`` settings, which a resume checks."""
        state = {**state, "run_record": self.record()}
        latest = atomic_torch_save(dict(state), self.ckpt_dir / "latest.pt",
                                   header={**checkpoint_header(state), "kind": "latest"})
        if step_state is not None:
            atomic_torch_save(dict(step_state), self.ckpt_dir / f"step_{int(step):08d}.pt",
                              header={**checkpoint_header(step_state), "kind": "step"})
        if self._tb is not None:
            self._tb.flush()
        _kill_after_checkpoint(step)
        return latest

    def record(self) -> dict[str, Any]:
        """``{"log_rows": {file: data rows}, "train": config.json's train settings}``."""
        from hpamoec.utils.io import read_json

        config = read_json(self.run_dir / "config.json", {})
        train = config.get("train") if isinstance(config, dict) else None
        return {"log_rows": {"progress.csv": self.progress.rows, "episodes.csv": self.episodes.rows},
                "train": json.loads(json.dumps(train, default=str)) if isinstance(train, dict) else None}

    def save_best(self, state: Mapping[str, Any]) -> Path:
        """``best.pt`` (atomic): the networks of the best validation so far (docs/experiments.md)."""
        return atomic_torch_save(dict(state), self.ckpt_dir / "best.pt",
                                 header={**checkpoint_header(state), "kind": "best"})

    def close(self) -> None:
        if getattr(self, "_tb", None) is not None:
            self._tb.close()
            self._tb = None
        if self._claimed:
            self._claimed = False
            release_run_dir(self.run_dir)


def checkpoint_header(state: Mapping[str, Any]) -> dict[str, Any]:
    """The small header stored inside a checkpoint: its format, method, step and (when the
    checkpoint stores it) the env config the agent was trained on."""
    config = state.get("config") or {}
    header = {"format": str(state.get("format", "")), "method": config.get("variant"),
              "num_timesteps": int((state.get("counters") or {}).get("num_timesteps", 0))}
    if state.get("env_config") is not None:
        header["env_config"] = state["env_config"]
    return header


def latest_checkpoint_step(run_dir: str | os.PathLike) -> int | None:
    """The step of ``run_dir``'s checkpoints/latest.pt, None when there is none; a damaged one
    raises ValueError naming the file (a resume must not mistake it for a fresh start)."""
    latest = Path(run_dir) / "checkpoints" / "latest.pt"
    return int(read_checkpoint_header(latest)["num_timesteps"]) if latest.exists() else None


def read_checkpoint_header(path: str | os.PathLike) -> dict[str, Any]:
    """``{"format", "method", "num_timesteps"}`` of a checkpoint, without loading its payload
    (a JSON checkpoint, e.g. the rule driver's, is read whole: it is only a config)."""
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(1)
    if not head:
        raise ValueError(f"{path} is not an hpamoec checkpoint: the file is empty")
    if head == b"{":
        try:
            return checkpoint_header(json.loads(path.read_text()))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path} is not an hpamoec checkpoint: {exc}") from None
    header = read_torch_header(path)
    if header is not None:
        return header
    data = read_checkpoint(path)  # a checkpoint written before headers existed: read it whole (safely)
    if not isinstance(data, dict) or "format" not in data:
        raise ValueError(f"{path} is not an hpamoec checkpoint")
    return checkpoint_header(data)


def last_logged_step(run_dir: str | os.PathLike) -> int | None:
    """The largest ``step`` in ``run_dir``'s progress.csv and episodes.csv (None: no rows)."""
    steps = []
    for name in LOG_FILES:
        path = Path(run_dir) / name
        if path.is_file():
            steps += [v for v in (_as_float(r.get("step")) for r in read_log_rows(path)[1]) if math.isfinite(v)]
    return int(max(steps)) if steps else None


def check_resumable(run_dir: str | os.PathLike, run_config: Mapping[str, Any]) -> None:
    """Refuse to resume a run folder whose checkpoints/latest.pt and logs are not one run
    (ValueError naming the files and the rule):

    - latest.pt is a step checkpoint (header ``kind`` "step": networks only; the buffer,
      optimisers and env would restart fresh and episodes.csv would diverge);
    - the logs run past the next checkpoint after latest.pt's step (``train.checkpoint_every``
      plus one vector step later), so a later latest.pt existed and this one was put back;
    - config.json's ``env_config`` differs from the copy latest.pt stores (config.json edited).
    """
    run_dir = Path(run_dir)
    latest = run_dir / "checkpoints" / "latest.pt"
    header = read_checkpoint_header(latest)
    step = int(header["num_timesteps"])
    if header.get("kind") == "step":
        raise ValueError(f"{latest} is a step checkpoint (step {step}: networks only, no replay buffer, optimisers "
                         f"or env), not the run's latest state; resuming it would diverge from the logs: restore the "
                         f"run's own latest.pt or start over with --overwrite")
    train = run_config.get("train") or {}
    every, roads = int(train.get("checkpoint_every") or 0), int(train.get("num_envs") or 1)
    logged = last_logged_step(run_dir)
    if every > 0 and logged is not None and logged > step + every + roads:  # a vector step overshoots by < B
        raise ValueError(f"{latest} is at step {step} but {run_dir}'s progress.csv/episodes.csv run to step {logged}, "
                         f"past the next checkpoint (every {every}); latest.pt is older than the logs: restore the "
                         f"run's own latest.pt or start over with --overwrite")
    diff = config_disagreement(run_config.get("env_config"), header.get("env_config"))
    if diff:
        raise ValueError(f"{run_dir / 'config.json'} and {latest} disagree on the env config ({diff}); config.json "
                         f"was edited: restore it (a resume continues the checkpoint's settings)")


#: the settings a resume may change: the agent's device (``--device``) and the budget (``--steps``)
RESUME_MAY_CHANGE = {"agent": ("device",), "train": ("steps",)}


def check_run_settings(run_dir: str | os.PathLike, run_config: Mapping[str, Any], agent_config: Mapping[str, Any],
                       record: Mapping[str, Any] | None, checkpoint: Any) -> None:
    """Refuse to resume when config.json's ``agent`` settings differ from the agent config the
    checkpoint holds, or its ``train`` settings from those the checkpoint recorded
    (``RunLogger.record``), except :data:`RESUME_MAY_CHANGE`: a ValueError naming the keys and
    both values (a resume continues the checkpoint's settings, and config.json would misrecord it)."""
    theirs = {"agent": json.loads(json.dumps(dict(agent_config), default=str)), "train": (record or {}).get("train")}
    for block, free in RESUME_MAY_CHANGE.items():
        ours, saved = run_config.get(block), theirs[block]
        if not isinstance(ours, Mapping) or not isinstance(saved, Mapping):
            continue
        diff = config_disagreement({k: v for k, v in ours.items() if k not in free},
                                   {k: v for k, v in saved.items() if k not in free}, prefix=block)
        if diff:
            raise ValueError(f"{Path(run_dir) / 'config.json'} and {checkpoint} disagree on the {block} settings "
                             f"({diff}); config.json was edited: restore it (a resume continues the checkpoint's "
                             f"settings)")


def config_disagreement(in_config: Any, in_checkpoint: Any, limit: int = 3, prefix: str = "") -> str:
    """``"key: A in config.json vs B in the checkpoint; ..."`` for the dotted keys (under
    ``prefix``) whose values differ as JSON; "" when they agree or either side is missing."""
    if not isinstance(in_config, Mapping) or not isinstance(in_checkpoint, Mapping):
        return ""
    diffs: list[str] = []

    def walk(a: Any, b: Any, key: str) -> None:
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            for k in sorted(set(a) | set(b), key=str):
                walk(a.get(k), b.get(k), f"{key}.{k}" if key else str(k))
        elif json.dumps(a, sort_keys=True, default=list) != json.dumps(b, sort_keys=True, default=list):
            diffs.append(f"{key}: {a!r} in config.json vs {b!r} in the checkpoint")

    walk(in_config, in_checkpoint, prefix)
    return "; ".join(diffs[:limit]) + ("; ..." if len(diffs) > limit else "")


def read_checkpoint(path: str | os.PathLike) -> Any:
    """A checkpoint's payload, loaded with ``weights_only=True`` (hpamoec.utils.safeload: tensors,
    containers and NumPy arrays; a file naming any other type is refused, UnsafeFileError, and
    never unpickled); a truncated, empty or foreign file is a one-line ValueError naming it."""
    from hpamoec.utils.safeload import UnsafeFileError, load_torch

    path = Path(path)
    said = io.StringIO()  # unpickling some random bytes prints a SystemError to sys.stderr before it fails
    try:
        with contextlib.redirect_stderr(said):
            data = load_torch(path)
    except (FileNotFoundError, UnsafeFileError):
        raise
    except Exception as exc:  # torch raises RuntimeError, EOFError, UnpicklingError, ... for damaged files
        detail = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise ValueError(f"{path} is not a readable checkpoint (damaged or truncated: {detail}); use another "
                         f"checkpoint, e.g. one of {path.parent}/step_*.pt") from None
    sys.stderr.write(said.getvalue())  # a load that worked: its warnings, as they were
    return data


def read_run_config(path: str | os.PathLike, required: tuple[str, ...] = ()) -> dict[str, Any]:
    """A run's config.json as a dict: one-line ValueError naming the file for invalid JSON, a
    non-object, or a missing ``required`` dotted key (e.g. ``"train.steps"``); FileNotFoundError
    when it is missing."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (a run folder's config.json)")
    try:
        data = json.loads(path.read_text())
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: not UTF-8 text ({exc.reason})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON (damaged or truncated?): {exc.msg} at line {exc.lineno} "
                         f"column {exc.colno}") from None
    except RecursionError:
        raise ValueError(f"{path} is not usable JSON: nested too deeply") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a JSON object (keys method, agent, env_config, train, ...), "
                         f"got a JSON {type(data).__name__}")
    for key in required:
        node: Any = data
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise ValueError(f"{path} has no key {key!r} (not written by `hpamoec train`, or edited)")
            node = node[part]
    return data


# ---------------------------------------------------------------------------------------------
# folders of many runs (a sweep's sweep.json, a front's front.json)
# ---------------------------------------------------------------------------------------------
def settings_diff(old: Mapping[str, Any], new: Mapping[str, Any], keys: Sequence[str]) -> list[tuple[str, Any, Any]]:
    """``(key, old value, new value)`` for each of ``keys`` whose values differ as JSON (so a
    tuple equals its list, and key order does not count)."""
    same = lambda a, b: json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # noqa: E731
    return [(k, old.get(k), new.get(k)) for k in keys if not same(old.get(k), new.get(k))]


def describe_diff(diff: Sequence[tuple[str, Any, Any]], old: str = "in the folder", new: str = "now") -> str:
    """One line for the errors that refuse other settings: ``key: A in the folder vs B now; ...``
    (``old`` / ``new``: where each value is)."""
    return "; ".join(f"{k}: {a!r} {old} vs {b!r} {new}" for k, a, b in diff)


def refuse_foreign_folder(folder: Path, settings_file: str, allowed: Iterable[str], what: str) -> None:
    """A folder without ``settings_file`` must hold nothing but ``allowed`` entries (and hidden
    ones) to become a folder of runs: a one-line ValueError naming the first foreign ones."""
    if not folder.is_dir() or (folder / settings_file).exists():
        return
    allowed = set(allowed)
    foreign = sorted(p.name for p in folder.iterdir() if p.name not in allowed and not p.name.startswith("."))
    if foreign:
        raise ValueError(f"--out {folder} is not a {what} folder (no {settings_file}) and holds other files "
                         f"({', '.join(foreign[:5])}); choose another --out")
