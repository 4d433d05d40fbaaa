"""A population of HPA-MoEC agents (agents/population.py): each member learns what it learns alone,
its run folder is a single run's, save/load/resume/predict per member, and the refusals."""

import csv

import numpy as np
import pytest
import torch

from hpamoec.agents import HPAMoEC
from hpamoec.agents.methods import method_spec
from hpamoec.agents.population import HPAMoECPopulation
from hpamoec.envs import make_vector_env

torch.set_num_threads(1)
SMALL = {"hidden_sizes": (16, 16), "batch_size": 16, "buffer_size": 500, "learning_starts": 64,
         "num_critics": 3, "device": "cpu", "log_interval": 40, "checkpoint_every": 80, "num_candidates": 4}
B = 2  # roads per member: 32 warm-up steps, then B updates per vector step
STEPS = 112  # 64 warm-up transitions, then 24 steps x 2 updates + 2 = 50 updates


def setup(seed, omega, variant="hpa-moec", **kw):
    cfg, env_cfg = method_spec(variant).resolve("cpu", {**SMALL, "seed": seed, "omega": omega, **kw},
                                                {"duration": 8.0})
    return make_vector_env(B, config=env_cfg, seed=seed), cfg


def nets(agent):
    return {f"{net}.{k}": v.detach().clone() for net in ("actor", "critic", "actor_target", "critic_target")
            for k, v in getattr(agent, net).state_dict().items()}


MEMBERS = [(3, (0.4, 0.6)), (5, (0.7, 0.3))]


@pytest.mark.parametrize("variant", ["hpa-moec", "hpa-mo"])
def test_member_learns_what_it_learns_alone(variant):
    alone = []
    for seed, omega in MEMBERS:
        env, cfg = setup(seed, omega, variant)
        agent = HPAMoEC(env, cfg).learn(STEPS)
        alone.append(agent)
    envs, cfgs = zip(*(setup(s, o, variant) for s, o in MEMBERS))
    pop = HPAMoECPopulation.build(envs, cfgs).learn(STEPS)
    for p, single in enumerate(alone):
        member = pop.member(p)
        assert member.num_updates == single.num_updates == 50 and member.num_timesteps == STEPS
        a, b = nets(single), nets(member)
        assert a.keys() == b.keys()
        for k in a:  # float32 tolerance: batched matmuls may sum in another order
            torch.testing.assert_close(b[k], a[k], rtol=1e-4, atol=1e-5, msg=k)
        # the same transitions: same actions drawn from the member's own streams
        np.testing.assert_array_equal(member.buffer.option[:STEPS], single.buffer.option[:STEPS])
        np.testing.assert_allclose(member.buffer.params[:STEPS], single.buffer.params[:STEPS], atol=1e-4)
        assert member.rng.bit_generator.state == single.rng.bit_generator.state
        sa, sb = single.critic_opt.state_dict()["state"], member.critic_opt.state_dict()["state"]
        for i in sa:
            torch.testing.assert_close(sb[i]["exp_avg_sq"], sa[i]["exp_avg_sq"], rtol=1e-3, atol=1e-8)
        assert member.last_log["train/updates"] == single.last_log["train/updates"]
        np.testing.assert_allclose(member.last_log["train/critic_loss"], single.last_log["train/critic_loss"], rtol=1e-4)
    # the members really differ (seed and omega)
    assert not torch.equal(nets(pop.member(0))["actor.body.0.weight"], nets(pop.member(1))["actor.body.0.weight"])


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_member_folders_save_load_resume_and_predict(tmp_path):
    # the schedules refer to the final 160 steps, so the straight run and the stopped one explore alike
    envs, cfgs = zip(*(setup(s, o, schedule_timesteps=STEPS + 48) for s, o in MEMBERS))
    dirs = [tmp_path / f"seed{s}" for s, _ in MEMBERS]
    pop = HPAMoECPopulation.build(envs, cfgs, dirs).learn(STEPS)
    # a single run in its own folder for the layout
    env, cfg = setup(*MEMBERS[0], schedule_timesteps=STEPS + 48)
    HPAMoEC(env, cfg, run_dir=tmp_path / "single").learn(STEPS)
    for d in dirs:
        assert sorted(p.name for p in d.iterdir()) == sorted(p.name for p in (tmp_path / "single").iterdir())
        assert sorted(p.name for p in (d / "checkpoints").iterdir()) == \
            sorted(p.name for p in (tmp_path / "single" / "checkpoints").iterdir())
        assert [r["step"] for r in rows(d / "progress.csv")] == [r["step"] for r in rows(tmp_path / "single" / "progress.csv")]
    # a member's checkpoint is an HPA-MoEC checkpoint: load it alone and predict like the member
    obs = np.asarray(envs[1].reset(seed=9)[0], dtype=np.float32)
    alone = HPAMoEC.load(dirs[1] / "checkpoints" / "latest.pt")
    (o1, a1), _ = alone.predict(obs)
    (o2, a2), _ = pop.member(1).predict(obs)
    np.testing.assert_array_equal(o1, o2)
    for x, y in zip(a1, a2):
        np.testing.assert_array_equal(x, y)
    # resume: the population from its members' checkpoints continues bit for bit like an
    # uninterrupted population, and as each member alone resumes (float32 tolerance)
    envs2, cfgs2 = zip(*(setup(s, o, schedule_timesteps=STEPS + 48) for s, o in MEMBERS))
    straight = HPAMoECPopulation.build(envs2, cfgs2).learn(STEPS + 48)
    copies = []
    for p, d in enumerate(dirs):
        copies.append(tmp_path / f"copy{p}.pt")
        copies[-1].write_bytes((d / "checkpoints" / "latest.pt").read_bytes())
    resumed = HPAMoECPopulation.load([d / "checkpoints" / "latest.pt" for d in dirs])
    assert resumed.num_timesteps == STEPS and resumed.members[0].run_dir == dirs[0]
    resumed.learn(STEPS + 48)
    for p in range(len(MEMBERS)):
        a, b = nets(straight.member(p)), nets(resumed.member(p))
        for k in a:
            torch.testing.assert_close(b[k], a[k], rtol=0, atol=0, msg=k)
        assert resumed.members[p].rng.bit_generator.state == straight.members[p].rng.bit_generator.state
    for p, c in enumerate(copies):
        alone = HPAMoEC.load(c)
        assert alone.run_dir is None
        alone.learn(STEPS + 48)
        a, b = nets(alone), nets(resumed.member(p))
        for k in a:
            torch.testing.assert_close(b[k], a[k], rtol=1e-4, atol=1e-5, msg=k)
    assert int(rows(dirs[0] / "progress.csv")[-1]["step"]) == STEPS + 48


def test_members_may_differ_only_in_seed_and_omega():
    (e0, c0), (e1, c1) = setup(0, (0.4, 0.6)), setup(1, (0.4, 0.6), gamma=0.8)
    with pytest.raises(ValueError, match=r"member 1: config.gamma = 0.8 differs .* only in seed, omega"):
        HPAMoECPopulation.build([e0, e1], [c0, c1])
    with pytest.raises(ValueError, match="one env, config"):
        HPAMoECPopulation.build([e0], [c0, c1])


def test_adam_implementations_agree():
    """config.adam changes the kernel, not the maths: 30 updates with each give the same weights."""
    out = {}
    for impl in ("single", "foreach", "fused"):
        env, cfg = setup(3, (0.4, 0.6), adam=impl)
        out[impl] = nets(HPAMoEC(env, cfg).learn(64 + 28))
    for impl in ("foreach", "fused"):
        for k in out["single"]:
            torch.testing.assert_close(out[impl][k], out["single"][k], rtol=1e-4, atol=1e-5, msg=k)


def test_device_auto_keeps_the_stacked_state_on_the_resolved_device():
    """The CUDA path on a CPU-only machine: device='auto' resolves (to CUDA where present) and the
    stacked tensors, Adam moments and an update follow it."""
    from hpamoec.utils.device import resolve_device

    envs, cfgs = zip(*(setup(s, o, device="auto") for s, o in MEMBERS))
    pop = HPAMoECPopulation.build(envs, cfgs).learn(64 + 2)  # B updates at 64 and at 66 transitions
    dev = resolve_device("auto")
    assert pop.members[0].num_updates == 4
    assert all(t.device.type == dev.type for t in pop.tensors.values())
    assert all(st["exp_avg"].device.type == dev.type for st in pop.critic_opt.state.values())
