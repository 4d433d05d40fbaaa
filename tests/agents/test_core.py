"""HPA-MoEC formulas against hand computations on tiny tensors."""

import numpy as np
import pytest
import torch

from hpamoec.agents import core
from hpamoec.agents.networks import Actor, MultiPassCritic

torch.set_num_threads(1)
OMEGA = torch.tensor([0.4, 0.6])


def constant_critic(bias: np.ndarray, state_dim=2, dims=(1, 1, 1), hidden=(4,)) -> MultiPassCritic:
    """Critic whose Q_ij(s, o, a) = bias[i, j, o] for every input (last layer weights zero)."""
    N, M, K = bias.shape
    c = MultiPassCritic(state_dim, dims, N, M, hidden)
    with torch.no_grad():
        c.net.weights[-1].zero_()
        c.net.biases[-1].copy_(torch.tensor(bias, dtype=torch.float32).reshape(N * M, 1, K))
    return c


def test_critic_losses_match_hand_computation_and_per_critic_gradient():
    q = torch.tensor([[[1.0], [3.0]], [[2.0], [2.0]]], requires_grad=True)  # [N=2, M=2, B=1]
    t = core.Targets(y_ij=torch.tensor([[[2.0], [2.0]], [[3.0], [1.0]]]), y_i=torch.tensor([[3.0], [1.0]]),
                     y_all=torch.tensor([4.0]))
    total, terms = core.critic_losses(q, t, OMEGA, (0.5, 0.2, 0.2, 0.1))
    # L_ij = 0.5 each (sum 2), L_i = 0.5 each (sum 1), L_all = 0.5 (4 - 2)^2 = 2, L_conv = [.5 .5 0 0]
    assert terms["L_ij"].item() == pytest.approx(0.5)
    assert terms["L_i"].item() == pytest.approx(0.5)
    assert terms["L_all"].item() == pytest.approx(2.0)
    assert terms["L_conv"].item() == pytest.approx(0.25)
    assert total.item() == pytest.approx(0.5 * 2 + 0.2 * 1 + 0.2 * 2 + 0.1 * 1)
    total.backward()
    # d L(theta_00) / d Q_00 = l1 (Q-y) + l2 (Qbar-y_i)/M + l3 omega_0 (Qall-y_all)/M + l4 (Q-Qbar) [stop-grad]
    expected = 0.5 * (1 - 2) + 0.2 * (2 - 3) / 2 + 0.2 * 0.4 * (2 - 4) / 2 + 0.1 * (1 - 2)
    assert q.grad[0, 0, 0].item() == pytest.approx(expected)  # -0.78


def test_targets_use_max_over_options_of_each_aggregate():
    # N=2, M=2, K=3. Per critic max vs max of mean vs max of Q_all differ on purpose.
    bias = np.array([[[1.0, 0.0, 0.0], [0.0, 0.0, 3.0]],
                     [[0.0, 2.0, 0.0], [0.0, 0.0, 1.0]]])
    critic = constant_critic(bias)
    actor = Actor(2, 3, (4,))
    s2 = torch.zeros(2, 2)
    r = torch.tensor([[1.0, 2.0], [0.5, -1.0]])  # [B, N]
    nt = torch.tensor([1.0, 0.0])  # second transition terminated
    t = core.compute_targets(critic, actor, s2, r, nt, OMEGA, 0.9)
    # per critic maxima: [[1, 3], [2, 1]]
    np.testing.assert_allclose(t.y_ij[:, :, 0].numpy(), [[1 + 0.9 * 1, 1 + 0.9 * 3], [2 + 0.9 * 2, 2 + 0.9 * 1]], rtol=1e-6)
    np.testing.assert_allclose(t.y_ij[:, :, 1].numpy(), [[0.5, 0.5], [-1.0, -1.0]], rtol=1e-6)  # no bootstrap
    # ensemble means: obj0 [0.5, 0, 1.5] -> 1.5; obj1 [0, 1, 0.5] -> 1
    np.testing.assert_allclose(t.y_i[:, 0].numpy(), [1 + 0.9 * 1.5, 2 + 0.9 * 1.0], rtol=1e-6)
    # Q_all = 0.4 m0 + 0.6 m1 = [0.2, 0.6, 0.9] -> 0.9; r_all = 0.4 + 1.2
    assert t.y_all[0].item() == pytest.approx(1.6 + 0.9 * 0.9)
    assert t.y_all[1].item() == pytest.approx(0.4 * 0.5 - 0.6)


def test_actor_loss_is_weighted_sum_over_critics_and_options_and_leaves_critics_alone():
    bias = np.array([[[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]], [[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]])
    critic = constant_critic(bias)
    actor = Actor(2, 3, (4,))
    loss = core.actor_loss(critic, actor, torch.zeros(5, 2), OMEGA)
    assert loss.item() == pytest.approx(-(0.4 * 6 + 0.6 * 9) / 2)
    loss.backward()
    assert all(p.grad is None for p in critic.parameters())
    assert all(p.grad is not None for p in actor.parameters())


def test_epistemic_uncertainty_is_weighted_population_variance():
    q = torch.tensor([[1.0, 3.0], [0.0, 4.0]]).view(2, 2, 1, 1)
    assert core.epistemic_uncertainty(q, OMEGA).item() == pytest.approx(0.4 * 1.0 + 0.6 * 4.0)
    assert core.epistemic_uncertainty(q[:, :1], OMEGA).item() == 0.0  # M = 1 -> 0


def tanh_critic() -> MultiPassCritic:
    """N=1, M=2, K=2 options of 1 parameter: Q_0 = 0, Q_1(s, o, a_o) = tanh(a_o) => sigma^2 = tanh(a)^2 / 4."""
    c = MultiPassCritic(1, (1, 1), 1, 2, (1,))
    with torch.no_grad():
        for p in c.parameters():
            p.zero_()
        c.net.weights[0][1, 1:, 0] = 1.0  # hidden = tanh(sum of the fed parameters) = tanh(a_o) in pass o
        c.net.weights[1][1, 0, :] = 1.0  # both heads copy the hidden unit
    return c


def test_uncertainty_and_gradient_known_answer():
    c = tanh_critic()
    a = torch.tensor([[0.3, -0.5]])
    grad, sig, _ = core.uncertainty_gradient(c, torch.zeros(1, 1), a, torch.tensor([1.0]))
    th = np.tanh([0.3, -0.5])
    np.testing.assert_allclose(sig.numpy()[0], th ** 2 / 4, rtol=1e-5)
    np.testing.assert_allclose(grad.numpy()[0], th * (1 - th ** 2) / 2, rtol=1e-5)


def test_candidate_selection_known_answer():
    c = tanh_critic()
    s, mu, w = torch.zeros(1, 1), torch.tensor([[0.3, -0.5]]), torch.tensor([1.0])
    # normalised G: unit steps k * varsigma / K along sign(G); sigma^2 grows with |a| -> the boundary
    pe = core.explore_parameters(c, s, mu, w, varsigma=1.0, num_candidates=10, normalize=True)
    np.testing.assert_allclose(pe.params.numpy()[0], [1.0, -1.0], atol=1e-6)
    pe = core.explore_parameters(c, s, mu, w, varsigma=0.1, num_candidates=10, normalize=True)
    np.testing.assert_allclose(pe.params.numpy()[0], [0.4, -0.6], atol=1e-6)
    np.testing.assert_allclose(pe.sigma2.numpy()[0], np.tanh([0.4, -0.6]) ** 2 / 4, rtol=1e-5)
    # literal Eq. A^-: raw G, the largest k = K gives mu + varsigma G
    pe = core.explore_parameters(c, s, mu, w, varsigma=1.0, num_candidates=10, normalize=False)
    th = np.tanh([0.3, -0.5])
    np.testing.assert_allclose(pe.params.numpy()[0], [0.3, -0.5] + th * (1 - th ** 2) / 2, rtol=1e-5)


def test_candidate_selection_matches_brute_force_on_random_critic():
    torch.manual_seed(0)
    c = MultiPassCritic(3, (2, 1, 2), 2, 4, (8, 8))
    s, mu = torch.randn(5, 3), torch.rand(5, 5) * 2 - 1
    pe = core.explore_parameters(c, s, mu, OMEGA, varsigma=0.7, num_candidates=6, normalize=True)
    grad, _, _ = core.uncertainty_gradient(c, s, mu, OMEGA)
    slices = [slice(0, 2), slice(2, 3), slice(3, 5)]
    for b in range(5):
        for o, sl in enumerate(slices):
            g = grad[b, sl] / grad[b, sl].norm()
            best, best_sig = None, -1.0
            for k in range(1, 7):
                cand = mu[b].clone()
                cand[sl] = (mu[b, sl] + k * 0.7 / 6 * g).clamp(-1, 1)
                sig = core.epistemic_uncertainty(c.q_all_options(s[b:b + 1], cand[None]), OMEGA)[0, o].item()
                if sig > best_sig:
                    best, best_sig = cand[sl], sig
            torch.testing.assert_close(pe.params[b, sl], best, atol=1e-5, rtol=1e-5)


def test_option_selection_both_branches():
    rng = np.random.default_rng(0)
    sigma2 = np.tile([[0.0, 1.0, 2.0]], (200000, 1))
    q_all = np.tile([[5.0, 0.0, 1.0]], (200000, 1))
    # exploring branch: varsigma * mean(sigma2) = 0.5 * 1 > 0.1 -> softmax(sigma2) sampling
    opts, explored = core.select_options(sigma2, q_all, 0.5, 0.1, rng)
    assert explored.all()
    p = np.exp([0.0, 1.0, 2.0]) / np.exp([0.0, 1.0, 2.0]).sum()
    np.testing.assert_allclose(np.bincount(opts, minlength=3) / len(opts), p, atol=0.005)  # ~5 sigma at 2e5 draws
    # greedy branch: varsigma * mean(sigma2) = 0.001 < 0.1 -> argmax Q_all
    opts, explored = core.select_options(sigma2, q_all, 0.001, 0.1, rng)
    assert not explored.any() and (opts == 0).all()


def test_decay_schedules():
    assert core.decay(1.0, 0.001, 0.0) == 1.0
    assert core.decay(1.0, 0.001, 0.5) == pytest.approx(10 ** -1.5)
    assert core.decay(1.0, 0.001, 2.0) == pytest.approx(0.001)
    assert core.decay(1.0, 0.0, 0.25, "linear") == pytest.approx(0.75)


def test_batched_forward_equals_each_member_alone():
    torch.manual_seed(1)
    c = MultiPassCritic(4, (2, 1), 2, 3, (16, 16))
    s, a = torch.randn(7, 4), torch.rand(7, 3) * 2 - 1
    q = c.q_all_options(s, a)
    opt = torch.tensor([0, 1, 1, 0, 1, 0, 0])
    qt = c.q_taken(s, opt, a)
    for e in range(6):
        i, j = divmod(e, 3)
        for o in range(2):
            x = torch.cat([s, a * c.mask[o]], -1)
            h = x
            for k, (w, b) in enumerate(zip(c.net.weights, c.net.biases)):
                h = h @ w[e] + b[e]
                if k < 2:
                    h = torch.tanh(h)
            torch.testing.assert_close(q[i, j, :, o], h[:, o])
            torch.testing.assert_close(qt[i, j][opt == o], h[opt == o, o])


def test_entropy_of_option_probabilities():
    from hpamoec.agents.core import entropy

    p = np.array([[1 / 3, 1 / 3, 1 / 3], [1.0, 0.0, 0.0], [0.5, 0.5, 0.0]])
    np.testing.assert_allclose(entropy(p), [np.log(3.0), 0.0, np.log(2.0)], atol=1e-12)
