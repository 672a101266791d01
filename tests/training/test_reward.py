"""The reaching reward grows as the tip approaches the target; its terms add up to it."""

from __future__ import annotations

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from training.config import RewardConfig
from training.reward import REWARD_TERMS, reaching_reward


def _reward(distance_m: torch.Tensor, cfg: RewardConfig) -> torch.Tensor:
    n = distance_m.shape[0]
    direction = torch.nn.functional.normalize(torch.randn(n, 3, dtype=torch.float64), dim=-1)
    target = torch.tensor([0.05, -0.02, -0.3], dtype=torch.float64).expand(n, 3)
    tip = target + distance_m[:, None] * direction
    prev = torch.full((n,), 0.05, dtype=torch.float64)
    return reaching_reward(tip, target, prev, torch.zeros(n, 6, dtype=torch.float64), cfg)[0]


@settings(max_examples=50, deadline=None)
@given(
    d=st.lists(st.floats(0.0, 0.5), min_size=2, max_size=20).filter(lambda v: len({round(x, 6) for x in v}) >= 2),
    progress=st.floats(0.0, 2.0),
    precision=st.floats(0.0, 5.0),
)
def test_reward_decreases_strictly_with_distance(d, progress, precision):
    cfg = RewardConfig(progress_weight=progress, precision_weight=precision)
    dist = torch.tensor(sorted({round(x, 6) for x in d}), dtype=torch.float64)  # distinct to 1 micron
    r = _reward(dist, cfg)
    assert torch.all(r[1:] < r[:-1])


def test_terms_sum_to_total_and_have_batch_shape():
    cfg = RewardConfig(progress_weight=0.5, action_weight=0.1)
    g = torch.Generator().manual_seed(0)
    tip, target = torch.randn(7, 3, generator=g), torch.randn(7, 3, generator=g)
    actions = torch.rand(7, 6, generator=g) * 2 - 1
    total, terms = reaching_reward(tip, target, torch.rand(7, generator=g), actions, cfg)
    assert total.shape == (7,) and set(terms) == set(REWARD_TERMS)
    assert torch.allclose(total, sum(terms[k] for k in REWARD_TERMS))
    assert torch.all(terms["action"] <= 0)


def test_reward_at_the_target_is_the_precision_bonus():
    cfg = RewardConfig()
    x = torch.tensor([[0.0, 0.1, -0.3]])
    total, terms = reaching_reward(x, x, torch.zeros(1), torch.zeros(1, 6), cfg)
    assert float(total) == cfg.precision_weight and float(terms["distance"]) == 0.0
