"""The training step (agents/step.py): compiled = eager for an agent and a population, the step-size
schedule, the compile rule, and that every committed run's agent config still loads."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from _toy import ToyParamEnv

from hpamoec.agents import HPAMoEC, make_config
from hpamoec.agents import core
from hpamoec.agents import step as train_step
from hpamoec.agents.config import config_from_dict
from hpamoec.agents.population import HPAMoECPopulation

torch.set_num_threads(1)
SMALL = {"hidden_sizes": (8,), "batch_size": 8, "buffer_size": 200, "learning_starts": 16, "device": "cpu",
         "num_critics": 2, "checkpoint_every": 0, "num_candidates": 2}
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def traced(monkeypatch):
    """compile_step with dynamo's tracing (fullgraph, the capturable Adam) but no code generation:
    the graph inductor would receive, in seconds; the inductor step itself is measured by
    ``hpamoec bench update`` / ``bench train`` (docs/performance.md)."""
    monkeypatch.setattr(train_step, "COMPILE_BACKEND", "eager")
    torch._dynamo.reset()
    yield
    torch._dynamo.reset()


def fill(agent_or_member, n=64, seed=0):
    rng = np.random.default_rng(seed)
    b = agent_or_member.buffer
    obs_dim, D = b.obs.shape[1], b.params.shape[1]
    b.add_batch(rng.uniform(-1, 1, (n, obs_dim)), rng.integers(0, 3, n), rng.uniform(-1, 1, (n, D)),
                rng.normal(size=(n, b.reward.shape[1])), rng.uniform(-1, 1, (n, obs_dim)), rng.random(n) < 0.1)


def weights(agent):
    return {f"{net}.{k}": v.detach().clone() for net in ("actor", "critic", "actor_target", "critic_target")
            for k, v in getattr(agent, net).state_dict().items()}


def test_compiled_step_equals_the_eager_step(traced):
    agents = {}
    for mode in ("off", "on"):
        agent = HPAMoEC(ToyParamEnv(), make_config("hpa-moec", "cpu", {**SMALL, "compile": mode,
                                                                      "max_grad_norm": 0.5}))
        fill(agent)
        stats = [agent._update() for _ in range(4)]
        agents[mode] = (agent, stats)
    (eager, s_e), (comp, s_c) = agents["off"], agents["on"]
    assert comp.uses_compiled_step() and not eager.uses_compiled_step()
    assert comp._step is not train_step.update_step and eager._step is train_step.update_step
    for a, b in zip(s_e, s_c):
        assert b.critic_loss == pytest.approx(a.critic_loss, rel=1e-5)
        assert b.actor_loss == pytest.approx(a.actor_loss, rel=1e-4, abs=1e-6)
    we, wc = weights(eager), weights(comp)
    for k in we:
        torch.testing.assert_close(wc[k], we[k], rtol=1e-4, atol=1e-6, msg=k)
    # the Adam state is torch's own format, so checkpoints do not change
    se, sc = eager.critic_opt.state_dict(), comp.critic_opt.state_dict()
    assert se["state"].keys() == sc["state"].keys() and float(sc["state"][0]["step"]) == 4.0
    torch.testing.assert_close(sc["state"][0]["exp_avg_sq"], se["state"][0]["exp_avg_sq"], rtol=1e-3, atol=1e-9)


def test_compiled_population_step_equals_the_eager_population(traced):
    from hpamoec.envs import make_vector_env

    pops = {}
    for mode in ("off", "on"):
        cfgs = [make_config("hpa-moec", "cpu", {**SMALL, "compile": mode, "seed": s, "omega": om})
                for s, om in ((1, (0.4, 0.6)), (2, (0.7, 0.3)))]
        envs = [make_vector_env(2, config={"duration": 4.0, "reward": {"weights": list(c.omega)}}, seed=c.seed)
                for c in cfgs]
        pop = HPAMoECPopulation.build(envs, cfgs)
        for p, m in enumerate(pop.members):
            fill(m, seed=p)
        for _ in range(3):
            pop._update()
        pops[mode] = pop
    for p in range(2):
        we, wc = weights(pops["off"].member(p)), weights(pops["on"].member(p))
        for k in we:
            torch.testing.assert_close(wc[k], we[k], rtol=1e-4, atol=1e-6, msg=f"member {p} {k}")


def test_linear_step_size_schedule_is_torchs_linear_lr():
    # LinearLR(start_factor=1, end_factor=0.25, total_iters=T): 1 - 0.75 t / T, then 0.25
    assert core.lr_factor(0, 100, "linear", 0.25) == 1.0
    assert core.lr_factor(40, 100, "linear", 0.25) == pytest.approx(0.7)
    assert core.lr_factor(100, 100, "linear", 0.25) == pytest.approx(0.25)
    assert core.lr_factor(500, 100, "linear", 0.25) == pytest.approx(0.25)
    assert core.lr_factor(40, 100, "constant", 0.25) == 1.0
    agent = HPAMoEC(ToyParamEnv(), make_config("hpa-moec", "cpu", {
        **SMALL, "lr_schedule": "linear", "critic_lr": 1e-3, "actor_lr": 1e-4, "total_timesteps": 116}))
    fill(agent)
    assert agent.learning_rates() == pytest.approx({"critic": 1e-3, "actor": 1e-4})
    for _ in range(50):  # 100 updates in the run: (116 - 16 learning_starts) x 1 update per transition
        agent._update()
    assert agent.learning_rates() == pytest.approx({"critic": 1e-3 * 0.625, "actor": 1e-4 * 0.625})
    # the optimizer records the step size it last used (update 50 ran at factor 1 - 0.75 * 49 / 100)
    assert agent.critic_opt.param_groups[0]["lr"] == pytest.approx(1e-3 * (1 - 0.75 * 0.49))


def test_compile_auto_is_on_for_long_runs_only():
    def uses(**kw):
        return HPAMoEC(ToyParamEnv(), make_config("hpa-moec", "cpu", {**SMALL, **kw})).uses_compiled_step()

    assert not uses(total_timesteps=3000)
    assert uses(total_timesteps=200_000)
    assert not uses(total_timesteps=200_000, compile="off")
    assert uses(total_timesteps=3000, compile="on")
    # configs saved before 'auto' held a bool; --set compile=true reads as 'on'
    assert make_config("hpa-moec", "cpu", {"compile": False}).compile == "off"
    assert make_config("hpa-moec", "cpu", {"compile": "true"}).compile == "on"
    with pytest.raises(ValueError, match="compile = 'fast': expected one of 'auto', 'on', 'off'"):
        make_config("hpa-moec", "cpu", {"compile": "fast"})


def test_every_committed_run_config_still_loads():
    paths = sorted((ROOT / "results").glob("**/config.json"))
    agent_cfgs = [json.loads(p.read_text()) for p in paths]
    hpa = [(p, c["agent"]) for p, c in zip(paths, agent_cfgs) if c.get("family") == "hpamoec"]
    assert len(hpa) >= 15, [str(p) for p in paths[:5]]
    for path, d in hpa:
        cfg = config_from_dict(d)  # a field added since then takes its default, which is the old behaviour
        assert cfg.lr_schedule == d.get("lr_schedule", "constant"), path
        assert cfg.compile == {True: "on", False: "off"}.get(d.get("compile"), d.get("compile", "auto")), path
    assert any(d.get("recipe") == "authors" for _, d in hpa)  # the recipe sweep's runs are among them


def test_compiled_exploration_equals_the_eager_one(traced):
    agent = HPAMoEC(ToyParamEnv(), make_config("hpa-moec", "cpu", {**SMALL, "num_candidates": 4}))
    obs = torch.rand(5, agent.obs_dim) * 2 - 1
    mu = agent.actor(obs).detach()
    args = (agent.critic, obs, mu, agent.omega, torch.tensor(0.3), 4, True)
    eager, comp = core.explore_parameters(*args), train_step.compile_step(core.explore_parameters)(*args)
    for name in ("params", "sigma2", "q_all", "sigma2_mu", "gradient"):
        torch.testing.assert_close(getattr(comp, name), getattr(eager, name), rtol=1e-5, atol=1e-7, msg=name)
    # the candidates moved away from mu(s) along the uncertainty gradient
    assert not torch.equal(eager.params, mu)


def test_the_traced_adam_is_torchs_adam():
    """adam_traced_ (the compiled step's Adam, scalars from adam_scalars) = torch.optim.Adam."""
    torch.manual_seed(0)
    ref = [torch.randn(4, 3), torch.randn(5)]
    ours = [p.clone() for p in ref]
    opt = torch.optim.Adam(ref, lr=0.01, foreach=False)
    mine = torch.optim.Adam(ours, lr=0.01)
    for _ in range(6):
        grads = [torch.randn_like(p) for p in ref]
        for p, g in zip(ref, grads):
            p.grad = g.clone()
        opt.step()
        state = train_step.adam_state(mine, ours)
        group = mine.param_groups[0]
        scalars = torch.tensor(train_step.adam_scalars(0.01, float(state[2][0]) + 1.0, group))
        with torch.no_grad():
            train_step.adam_traced_(ours, grads, state, scalars, group)
    for a, b in zip(ours, ref):
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)
    assert float(mine.state[ours[0]]["step"]) == 6.0  # the optimizer's own step count moves too


def test_the_compiled_tanh_is_within_2e_7_of_torchs(monkeypatch):
    """The inductor step compiles tanh as 2 / (1 + exp(-2x)) - 1 (agents/step.py): that formula's
    float32 error over the whole range, and that compile_step asks for it."""
    x = torch.linspace(-30.0, 30.0, 200_001)
    assert float((2 / (1 + torch.exp(-2 * x)) - 1 - torch.tanh(x)).abs().max()) < 2e-7
    seen = {}
    monkeypatch.setattr(torch, "compile", lambda fn, **kw: seen.update(kw) or fn)
    train_step.compile_step(lambda: None)
    assert seen["backend"] == "inductor" and seen["options"] == {"cpp.use_decompose_tanh": True}
