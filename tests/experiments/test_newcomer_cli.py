"""What a newcomer meets first (issue 40): bare `hpamoec zoo` lists the models, a missing extra
names the checkout's install, and the progress line's count and collision flag read plainly."""

import builtins

import pytest

from hpamoec import cli
from hpamoec.experiments.zoo import format_table
from hpamoec.utils.progress import ProgressLines, is_progress_line


def test_bare_zoo_lists_the_models_as_zoo_list(capsys):
    assert cli.main(["zoo", "list"]) == 0
    listed = capsys.readouterr().out
    assert cli.main(["zoo"]) == 0
    assert capsys.readouterr().out == listed == format_table() + "\n"
    assert "hpa-moec" in listed


@pytest.mark.parametrize("module,call,extra", [
    ("pymoo", lambda: __import__("hpamoec.experiments.pareto", fromlist=["load_pymoo"]).load_pymoo(
        "pymoo.indicators.hv", "HV"), "front"),
    ("ray", lambda: __import__("hpamoec.experiments.pool", fromlist=["import_ray"]).import_ray(), "ray"),
])
def test_a_missing_extra_names_the_checkouts_install(monkeypatch, module, call, extra):
    real_import = builtins.__import__

    def no_extra(name, *args, **kwargs):
        if name == module or name.startswith(module + "."):
            raise ModuleNotFoundError(f"No module named {module!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_extra)
    with pytest.raises(ValueError) as err:
        call()
    assert f'pip install -e ".[{extra}]" from the hpamoec checkout' in str(err.value)
    assert "hpamoec[" not in str(err.value)  # not an index's package name


def test_the_count_never_passes_its_total(capsys):
    bar = ProgressLines(3000, desc="hpa-moec", seconds=3600)
    bar.update(2992)
    assert "2,992/3,000 step (100%)" in bar.line()  # 99.7 %, rounded
    bar.update(16)  # 16 roads step at once: the run ends at 3,008
    assert "3,008/3,008 step (100%)" in bar.line() and "ETA 0s" in bar.line()


def test_a_training_runs_progress_names_the_last_episodes_collision_flag(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HPAMOEC_PROGRESS_SECONDS", "0")
    assert cli.main(["train", "--algo", "hpa-mo", "--steps", "90", "--num-envs", "4", "--env-set", "duration=5",
                     "--set", "learning_starts=16", "--set", "batch_size=8", "--set", "hidden_sizes=8",
                     "--eval-every", "0", "--out", str(tmp_path / "run")]) == 0
    progress = [line for line in capsys.readouterr().out.splitlines() if is_progress_line(line)]
    assert "92/92 step (100%)" in progress[-1], progress[-1]  # 90 rounded up to whole steps of 4 roads
    postfix = progress[-1].split(" | ")[1]
    assert "last-ep-collision " in postfix and ", collision " not in postfix, postfix


STARTS = {
    "train": (["train", "--algo", "rule", "--steps", "16", "--num-envs", "1", "--env-set", "duration=2"],
              "starting train rule"),
    "evaluate": (["evaluate", "--algo", "rule", "--episodes", "1", "--num-envs", "1", "--env-set", "duration=2"],
                 "starting evaluate rule: 1 episode(s)"),
    "render": (["render", "--algo", "rule", "--seconds", "1"], "starting render rule: 1 s"),
}


@pytest.mark.parametrize("name", sorted(STARTS))
def test_a_long_command_says_it_started_before_loading_torch(name, tmp_path):
    """Piped, the first line comes before the imports and set-up that take seconds (no torch yet)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    argv, expected = STARTS[name]
    argv = [*argv, "--out", str(tmp_path / ("clip.gif" if name == "render" else "out" if name == "train" else "e.csv"))]
    code = ("import sys\nimport hpamoec.utils.progress as p\nreal = p.starting\n"
            "def starting(what, file=None):\n"
            "    real(what, file)\n    print('torch loaded' if 'torch' in sys.modules else 'no torch yet', flush=True)\n"
            "p.starting = starting\nfrom hpamoec.cli import main\n"
            f"sys.exit(main({argv!r}))")
    src = str(Path(__file__).resolve().parents[2] / "src")
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].endswith(expected) and lines[0].startswith("[") and lines[1] == "no torch yet", lines[:3]
    assert not any(line.endswith(expected) for line in lines[2:])  # once


def test_render_counts_its_frames_then_says_it_writes(tmp_path, capsys, monkeypatch):
    from hpamoec.experiments.render import render_episode

    monkeypatch.setenv("HPAMOEC_PROGRESS_SECONDS", "0")
    res = render_episode(None, tmp_path / "clip.gif", algo="rule", seconds=2.0, progress=True)
    lines = capsys.readouterr().out.splitlines()
    counts = [line.split(": ")[1].split(" ")[0] for line in lines if is_progress_line(line)]
    assert counts[-1] == f"{res['frames']}/31" == "31/31" and len(counts) >= 2  # 2 s at 15 Hz + the first frame
    assert lines[-1] == f"writing 31 frames to {tmp_path / 'clip.gif'}"
    assert (tmp_path / "clip.gif").stat().st_size > 0


@pytest.mark.parametrize("columns, kind", [(0, "ProgressLines"), (80, "Bar")])
def test_a_terminal_of_no_width_gets_plain_progress_lines(columns, kind):
    """A 0x0 pty (`script -c`, some CI runners, `docker exec -t`): a tqdm bar would draw nothing."""
    import fcntl
    import os
    import pty
    import struct
    import subprocess
    import sys
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24 if columns else 0, columns, 0, 0))
    code = ("import sys; from hpamoec.utils.progress import progress_bar; "
            "print(type(progress_bar(10)).__name__, file=sys.stderr)")
    try:
        subprocess.run([sys.executable, "-c", code], stdin=slave, stdout=slave, stderr=slave, timeout=120, check=True)
        out = os.read(master, 4096).decode(errors="replace")
    finally:
        os.close(slave)
        os.close(master)
    assert kind in out, out
