"""No committed file under results/ or docs/ names an absolute path of the machine that made it.

Reports, sweep.json and eval JSONs are committed; a path such as /work/runs/cpu20k in them means
nothing on a reader's machine (the eval JSON records its checkpoint relative to the run folder,
`hpamoec export` rewrites older absolute ones, experiments/export.py)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:work|tmp|root|home|Users|mnt|scratch)/")
BINARY = (".png", ".gif", ".mp4", ".pt", ".jpg")


def committed_files(*folders: str) -> list[Path]:
    """The files git tracks under ``folders`` (every file there when this is not a git checkout)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", *folders], cwd=ROOT, capture_output=True, check=True).stdout
        names = [n for n in out.decode().split("\0") if n]
    except (OSError, subprocess.CalledProcessError):
        names = [str(p.relative_to(ROOT)) for f in folders for p in (ROOT / f).rglob("*") if p.is_file()]
    return [ROOT / n for n in names if (ROOT / n).is_file()]


def test_no_committed_result_or_doc_names_a_machine_path():
    files = committed_files("results", "docs")
    assert len(files) > 100  # the results and reports are there
    found = {}
    for path in files:
        if path.suffix in BINARY:
            continue
        for line in path.read_text(errors="replace").splitlines():
            if MACHINE_PATH.search(line):
                found.setdefault(str(path.relative_to(ROOT)), line.strip()[:160])
    assert not found, f"{len(found)} committed files name a machine path, e.g. {sorted(found.items())[:3]}"


def test_the_pattern_finds_machine_paths_and_spares_relative_ones():
    assert MACHINE_PATH.search('"checkpoint": "/work/runs/cpu20k/hpa/seed0/checkpoints/latest.pt"')
    assert MACHINE_PATH.search("# Report of `/tmp/x`") and MACHINE_PATH.search("see /home/me/runs")
    for fine in ('"checkpoint": "checkpoints/latest.pt"', "runs/work/x", "docs/tmp/y", "~/home/z", "a.b/tmp/c"):
        assert not MACHINE_PATH.search(fine), fine
