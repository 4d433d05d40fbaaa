"""Run folders shared by every method (HPA-MoEC and the SB3 baselines); docs/architecture.md.

```
RUN_DIR/
  config.json        resolved config (method, env, agent)
  progress.csv       one row per log interval (train/..., objective/..., eval/... keys)
  episodes.csv       one row per finished training episode
  tb/                TensorBoard events (same keys as progress.csv)
  checkpoints/       latest.pt (atomic) and step_XXXXXXXX.pt
```

CSV files keep one header; when a new key appears the file is rewritten (atomically) with the
widened header, so columns never shift. On resume from step S, rows with ``step > S`` (written
after the checkpoint by the interrupted run) are dropped, and TensorBoard purges events after S.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any, Mapping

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


class CsvTable:
    """An append-only CSV whose header grows with new keys; the first column is ``step``."""

    def __init__(self, path: Path, truncate_after_step: int | None = None):
        self.path = Path(path)
        self.header: list[str] = []
        if self.path.exists():
            with open(self.path, newline="") as fh:
                reader = csv.DictReader(fh)
                self.header = list(reader.fieldnames or [])
                rows = list(reader)
            if truncate_after_step is not None:
                kept = [r for r in rows if _as_float(r.get("step")) <= truncate_after_step]
                if len(kept) != len(rows):
                    self._rewrite(kept)

    def _rewrite(self, rows: list[Mapping[str, Any]]) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.header, restval="")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write(self.path, lambda fh: fh.write(buf.getvalue()), mode="w")

    def append(self, row: Mapping[str, Any]) -> None:
        row = {k: _fmt(v) for k, v in row.items()}
        new = [k for k in row if k not in self.header]
        if new or not self.path.exists():
            old = []
            if self.path.exists():
                with open(self.path, newline="") as fh:
                    old = list(csv.DictReader(fh))
            self.header = (["step"] if "step" not in self.header else []) + self.header
            self.header += [k for k in new if k not in self.header]
            self._rewrite([*old, row])
            return
        with open(self.path, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=self.header, restval="").writerow(row)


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

    ``resume_step``: continue an existing run folder from that step (see module doc).
    """

    def __init__(self, run_dir: str | os.PathLike, resume_step: int | None = None, tensorboard: bool = True):
        self.run_dir = Path(run_dir)
        self.ckpt_dir = self.run_dir / "checkpoints"
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        self.progress = CsvTable(self.run_dir / "progress.csv", resume_step)
        self.episodes = CsvTable(self.run_dir / "episodes.csv", resume_step)
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.run_dir / "tb"), purge_step=resume_step)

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
        """``latest.pt`` (atomic) and, if ``step_state`` is given, ``step_XXXXXXXX.pt``."""
        latest = atomic_torch_save(dict(state), self.ckpt_dir / "latest.pt", header=checkpoint_header(state))
        if step_state is not None:
            atomic_torch_save(dict(step_state), self.ckpt_dir / f"step_{int(step):08d}.pt",
                              header=checkpoint_header(step_state))
        if self._tb is not None:
            self._tb.flush()
        _kill_after_checkpoint(step)
        return latest

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
            self._tb = None


def checkpoint_header(state: Mapping[str, Any]) -> dict[str, Any]:
    """The small header stored inside a checkpoint: its format, method and step."""
    config = state.get("config") or {}
    return {"format": str(state.get("format", "")), "method": config.get("variant"),
            "num_timesteps": int((state.get("counters") or {}).get("num_timesteps", 0))}


def read_checkpoint_header(path: str | os.PathLike) -> dict[str, Any]:
    """``{"format", "method", "num_timesteps"}`` of a checkpoint, without loading its payload
    (a JSON checkpoint, e.g. the rule driver's, is read whole: it is only a config)."""
    import json

    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(1)
    if head == b"{":
        try:
            return checkpoint_header(json.loads(path.read_text()))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path} is not an hpamoec checkpoint: {exc}") from None
    header = read_torch_header(path)
    if header is not None:
        return header
    import torch  # a checkpoint written before headers existed: read it whole

    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise ValueError(f"{path} is not an hpamoec checkpoint: {exc}") from None
    if not isinstance(data, dict) or "format" not in data:
        raise ValueError(f"{path} is not an hpamoec checkpoint")
    return checkpoint_header(data)
