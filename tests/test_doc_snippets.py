"""Every ```python block of README.md and docs/*.md runs as written, and every `hpamoec ...`
command of their ```bash blocks parses, so that a doc change that breaks one fails here.

Each Python block runs on its own, in a fresh namespace, in an empty folder (the runs it writes
go there). Two documented substitutions, nothing else:
- ``/path/to/highD/data``, the docs' placeholder for a HighD folder, becomes a folder of synthetic
  recordings (ids 1, 2 and 25, from ``hpamoec.data.synth``).
- The quick test runs every ``.learn(N)`` at N // 16 transitions (the order of the budgets, and so
  a resume to a larger one, is kept); the slow twin runs the blocks exactly as written.
A block that needs an optional extra (highway-env, Stable-Baselines3) is skipped when it is missing.
"""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```(\w+)[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)
HIGHD_PLACEHOLDER = "/path/to/highD/data"
LEARN = re.compile(r"\.learn\(([\d_]+)")
# what a block names -> the module of the optional extra it needs
EXTRAS = {"highway_engine": "highway_env", "highway-v0": "highway_env", "SB3Agent": "stable_baselines3",
          "SB3VecEnv": "stable_baselines3"}


def blocks(language: str) -> list[tuple[str, str]]:
    """(``page:line``, code) of every ``language`` block of the pages."""
    out = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for m in BLOCK.finditer(text):
            if m.group(1) == language:
                out.append((f"{page.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}", m.group(2)))
    return out


PYTHON = blocks("python")
LEARNING = [(where, code) for where, code in PYTHON if LEARN.search(code)]


def quick(code: str) -> str:
    """``code`` with every ``.learn(N`` at N // 16 transitions."""
    return LEARN.sub(lambda m: f".learn({int(m.group(1).replace('_', '')) // 16}", code)


@pytest.fixture(scope="module")
def highd_dir(tmp_path_factory):
    from hpamoec.data.synth import SynthConfig, synthesise

    root = tmp_path_factory.mktemp("highd")
    synthesise(root, SynthConfig(recordings=2, first_id=1, seconds=40.0))
    synthesise(root, SynthConfig(recordings=1, first_id=25, seconds=40.0))
    return root


def run_block(code: str, highd_dir: Path, folder: Path, monkeypatch) -> None:
    for name, module in EXTRAS.items():
        if name in code and importlib.util.find_spec(module) is None:
            pytest.skip(f"needs {module} (an optional extra)")
    monkeypatch.chdir(folder)
    code = code.replace(HIGHD_PLACEHOLDER, str(highd_dir))
    exec(compile(code, "<doc snippet>", "exec"), {"__name__": "__doc_snippet__"})


def test_the_pages_hold_the_blocks_this_test_runs():
    """The extraction finds the blocks (a changed fence style would otherwise skip them all)."""
    where = {w.split(":")[0] for w, _ in PYTHON}
    assert {"docs/agent.md", "docs/baselines.md", "docs/mdp.md", "docs/zoo.md", "docs/highd.md"} <= where
    assert {w.split(":")[0] for w, _ in LEARNING} >= {"docs/agent.md", "docs/baselines.md"}
    assert quick("a.learn(2_048); b.learn(64, progress_bar=True)") == "a.learn(128); b.learn(4, progress_bar=True)"


@pytest.mark.parametrize("where,code", PYTHON, ids=[w for w, _ in PYTHON])
def test_python_block_runs(where, code, highd_dir, tmp_path, monkeypatch):
    run_block(quick(code), highd_dir, tmp_path, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize("where,code", LEARNING, ids=[w for w, _ in LEARNING])
def test_learning_block_runs_at_its_written_budget(where, code, highd_dir, tmp_path, monkeypatch):
    run_block(code, highd_dir, tmp_path, monkeypatch)


def hpamoec_commands() -> list[tuple[str, list[str]]]:
    """(``page:line``, argv) of every ``hpamoec ...`` command in the bash blocks (after ``&&``,
    ``|``, ``;`` or ``&`` too, redirections dropped); commands with placeholders (``...``, ``<...>``, ``$VAR``) are left out."""
    out = []
    for where, code in blocks("bash"):
        for line in code.replace("\\\n", " ").splitlines():
            line = line.split(" #")[0] if not line.lstrip().startswith("#") else ""
            line = re.sub(r"\s\d?>>?\s*&?\S+", "", line)  # redirections: > log, 2>&1
            for part in re.split(r"&&|\|\||[|;&]", line):
                words = shlex.split(part.strip()) if part.strip() else []
                if words[:1] == ["hpamoec"] and not any(("..." in w or "<" in w or "$" in w) for w in words):
                    out.append((where, words[1:]))
    return out


COMMANDS = hpamoec_commands()


def test_the_bash_blocks_hold_commands():
    assert len(COMMANDS) >= 20 and any(argv[:1] == ["train"] for _, argv in COMMANDS)


@pytest.mark.parametrize("where,argv", COMMANDS, ids=[f"{w} {' '.join(a)[:60]}" for w, a in COMMANDS])
def test_hpamoec_command_in_the_docs_parses(where, argv, capsys):
    from hpamoec import cli

    try:
        cli.build_parser(argv).parse_args(argv)
    except SystemExit as exc:
        if exc.code:  # 0: a --help in the docs
            pytest.fail(f"{where}: hpamoec {' '.join(argv)}: {capsys.readouterr().err.strip()}")
