"""The straight-through hard Gumbel-softmax: one-hot forward, and the gradient reaches f."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from vmsr_train.nets import NUM_ACTIONS, ModelSpec, SubroutinePolicy, TrajectoryEncoder

SPEC = ModelSpec(image_height=24, image_width=32, hidden_size=16, feature_size=16, subroutine_length=10)


def _batch(n=6):
    g = torch.Generator().manual_seed(0)
    actions = torch.randint(1, 4, (n, SPEC.subroutine_length), generator=g)
    obs = torch.randn(n, SPEC.subroutine_length, 3, 24, 32, generator=g)
    prev = F.one_hot(torch.cat([torch.zeros(n, 1, dtype=torch.long), actions[:, :-1]], 1), NUM_ACTIONS).float()
    return actions, obs, prev


def _loss(f, pi, z_from_e):
    actions, obs, prev = _batch()
    e = f(F.one_hot(actions, NUM_ACTIONS).float())
    z = z_from_e(e)
    logits = pi.unroll(obs, z, prev)
    return F.cross_entropy(logits.reshape(-1, NUM_ACTIONS), actions.reshape(-1)), z


def test_straight_through_gradient_reaches_the_encoder():
    torch.manual_seed(0)
    f, pi = TrajectoryEncoder(SPEC), SubroutinePolicy(SPEC)
    loss, z = _loss(f, pi, lambda e: F.gumbel_softmax(e, tau=1.0, hard=True))
    # Forward: exactly one-hot.
    assert torch.all((z == 0) | (z == 1)) and torch.all(z.sum(1) == 1)
    loss.backward()
    grads = [p.grad for p in f.parameters()]
    assert all(g is not None for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_without_straight_through_f_gets_no_gradient():
    """Contrast: a plain argmax one-hot cuts f off, which is what the Gumbel trick avoids."""
    torch.manual_seed(0)
    f, pi = TrajectoryEncoder(SPEC), SubroutinePolicy(SPEC)
    loss, _ = _loss(f, pi, lambda e: F.one_hot(e.argmax(1), SPEC.num_subroutines).float())
    loss.backward()
    assert all(p.grad is None for p in f.parameters())
