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
    ("pymoo", lambda: __import__("hpamoec.experiments.front", fromlist=["_pymoo"])._pymoo(
        "pymoo.indicators.hv", "HV"), "front"),
    ("ray", lambda: __import__("hpamoec.experiments.sweep", fromlist=["_import_ray"])._import_ray(), "ray"),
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
