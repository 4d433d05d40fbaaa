"""The shared CLI arguments (experiments/cli_args.py) and the sweep's one settings object."""

import pytest

from hpamoec.agents.config import HPAMoECConfig
from hpamoec.cli import build_parser
from hpamoec.experiments.sweep import SweepConfig, sweep
from hpamoec.utils.config import field_docs


def test_config_flags_carry_the_config_field_docs(capsys):
    docs = field_docs(HPAMoECConfig)
    for cmd in ("train", "sweep"):
        with pytest.raises(SystemExit):
            build_parser().parse_args([cmd, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert docs["checkpoint_every"].rstrip(".") in text, cmd
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert docs["device"].rstrip(".") in text and "stable" not in text


def test_sweep_settings_from_the_command_line():
    args = build_parser().parse_args(["sweep", "--methods", "sac-h,hpa-moec,rule", "--seeds", "0-2,7", "--steps", "64",
                                      "--out", "x", "--set", "hpa-moec:batch_size=8", "--env-set", "duration=20",
                                      "--scenarios", "sim"])
    cfg = SweepConfig.from_args(args)
    assert cfg.methods == ("hpa-moec", "sac-h", "rule") and cfg.seeds == (0, 1, 2, 7)
    assert cfg.overrides == {"hpa-moec": {"batch_size": "8"}, "sac-h": {}}
    assert cfg.env_overrides == {"duration": 20} and cfg.scenarios == ("sim",) and cfg.preset == "cpu"
    assert (cfg.num_envs, cfg.episodes, cfg.torch_threads, cfg.device) == (16, 200, None, "auto")


def test_sweep_refuses_bad_settings_before_writing(tmp_path):
    with pytest.raises(ValueError, match="--steps must be >= 1"):
        sweep(SweepConfig(out=str(tmp_path / "s"), methods=("rule",), steps=0))
    with pytest.raises(ValueError, match="omega.*reward.weights"):
        sweep(SweepConfig(out=str(tmp_path / "s"), methods=("hpa-moec",), steps=8,
                          overrides={"hpa-moec": {"omega": "0.5,0.5"}}, env_overrides={"reward": {"weights": [0.2, 0.8]}}))
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("argv, flag", [
    (["train", "--algo", "hpa-moec", "--set", "seed=7"], "use --seed"),
    (["sweep", "--methods", "hpa-moec", "--seeds", "0-5", "--steps", "8", "--set", "seed=7"], "use --seed"),
    (["sweep", "--methods", "hpa-moec", "--steps", "8", "--set", "hpa-moec:device=cpu"], "use --device"),
    (["train", "--algo", "dqn", "--set", "total_timesteps=5000", "--steps", "3000"], "use --steps"),
    (["front", "--methods", "hpa-moec", "--steps", "8", "--set", "checkpoint_every=10"], "use --checkpoint-every"),
    (["train", "--algo", "hpa-moec", "--set", "recipe=authors"], "use --recipe"),
    (["sweep", "--methods", "hpa-moec", "--steps", "8", "--set", "hpa-moec:variant=hpa"], "use --algo"),
])
def test_a_set_of_a_key_with_its_own_flag_is_refused(tmp_path, capsys, argv, flag):
    """--set seed=7 over --seeds 0-5 trained six identical runs reported as six seeds."""
    from hpamoec.cli import main

    assert main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and flag in err and "has its own flag" in err, err
    assert not (tmp_path / "x").exists()


def test_a_key_given_twice_is_refused_and_a_methods_own_value_wins():
    """The later of two --set / --env-set values used to win silently; a METHOD: value now wins over a
    plain one in either order, and the same key twice in one scope is refused."""
    from hpamoec.experiments.flags import parse_method_overrides
    from hpamoec.utils.config import parse_env_overrides, parse_overrides

    for items in (["sac-h:learning_rate=3e-4", "learning_rate=1e-3"], ["learning_rate=1e-3", "sac-h:learning_rate=3e-4"]):
        got = parse_method_overrides(items, ["sac-h", "dqn", "rule"])
        assert got == {"sac-h": {"learning_rate": "3e-4"}, "dqn": {"learning_rate": "1e-3"}}
    for items, needle in ((["learning_rate=1e-3", "learning_rate=3e-4"], "--set learning_rate is given twice"),
                          (["dqn:gamma=0.9", "dqn:gamma=0.8"], "--set dqn:gamma is given twice")):
        with pytest.raises(ValueError, match=needle):
            parse_method_overrides(items, ["sac-h", "dqn"])
    with pytest.raises(ValueError, match="--set learning_rate is given twice"):
        parse_overrides(["learning_rate=1e-3", "learning_rate=3e-4"])
    with pytest.raises(ValueError, match="--env-set duration is given twice"):
        parse_env_overrides(["duration=60", "duration=80"])
    with pytest.raises(ValueError, match="--env-set action.acc_max is given twice"):
        parse_env_overrides(["action.acc_max=2", "action.acc_max=3"])
    assert parse_env_overrides(["action.acc_max=2", "action.steer_max=0.5"]) == {"action": {"acc_max": 2, "steer_max": 0.5}}


def test_render_refuses_a_duration_beside_seconds(tmp_path, capsys):
    from hpamoec.cli import main

    assert main(["render", "--random", "--out", str(tmp_path / "x.gif"), "--env-set", "duration=5"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--env-set duration and --seconds set the same thing" in err, err
    assert not (tmp_path / "x.gif").exists()


def test_every_command_and_action_offers_debug(capsys):
    # the one-line errors hide tracebacks; --debug shows them, on every command (zoo's and highd's
    # actions and each benchmark included)
    from hpamoec.cli import COMMANDS, main

    words = [[c] for c in COMMANDS if c not in ("zoo", "highd", "bench")]
    words += [["zoo", "list"], ["zoo", "add"], ["highd", "synth"], ["highd", "info"], ["bench", "sim"]]
    for w in words:
        with pytest.raises(SystemExit):
            main([*w, "--help"])
        assert "--debug" in capsys.readouterr().out, w


@pytest.mark.parametrize("before, after", [(["zoo"], ["list"]), (["highd"], ["info", "x"]), (["bench"], ["sim"])])
def test_debug_counts_before_or_after_the_action(before, after):
    # a sub-action's own --debug default used to overwrite the command's: `zoo --debug list` lost it
    from hpamoec.cli import build_parser

    for argv, want in [([*before, "--debug", *after], True), ([*before, *after, "--debug"], True),
                       ([*before, *after], False)]:
        assert build_parser(argv).parse_args(argv).debug is want, argv


@pytest.mark.parametrize("argv", [["train", "--algo", "rule", "--steps", "1"], ["sweep", "--methods", "rule", "--steps", "1"]])
@pytest.mark.parametrize("threads", ["100000", "257", "-1"])
def test_torch_threads_beyond_any_machine_are_refused_before_any_work(tmp_path, capsys, argv, threads):
    from _cli import one_line_error
    from hpamoec.cli import main

    out = tmp_path / "out"
    assert main([*argv, "--out", str(out), "--torch-threads", threads]) == 2
    one_line_error(capsys, f"--torch-threads {threads}: expected an integer in [0, 256] (0 = torch's default)")
    assert not out.exists()


def test_torch_threads_rule_bounds():
    from hpamoec.utils.device import check_threads

    for ok in (None, 0, 1, 256):
        check_threads(ok)
    for bad in (257, -1, 2.5, True, "4"):
        with pytest.raises(ValueError, match=r"sweep.json torch_threads .*: expected an integer in \[0, 256\]"):
            check_threads(bad, "sweep.json torch_threads")
