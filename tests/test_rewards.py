from __future__ import annotations

import pytest
import torch

from torchrl_lapal import REWARD_FORMS, logits_to_reward


def test_forms_match_their_formulas():
    x = torch.linspace(-8, 8, 101, dtype=torch.float64)
    d = torch.sigmoid(x)
    torch.testing.assert_close(logits_to_reward(x, "gail"), -torch.log(1 - d))
    torch.testing.assert_close(logits_to_reward(x, "log_d"), torch.log(d))
    torch.testing.assert_close(logits_to_reward(x, "softplus"), torch.log(d))
    torch.testing.assert_close(logits_to_reward(x, "airl"), torch.log(d) - torch.log(1 - d))


@pytest.mark.parametrize("form", REWARD_FORMS)
def test_finite_and_monotone_for_extreme_logits(form):
    x = torch.tensor([-1e4, -100.0, -30.0, 0.0, 30.0, 100.0, 1e4])
    r = logits_to_reward(x, form)
    assert torch.isfinite(r).all()
    assert (r[1:] >= r[:-1]).all()  # more expert-like never earns less
    x = x.clone().requires_grad_(True)
    logits_to_reward(x, form).sum().backward()
    assert torch.isfinite(x.grad).all()


def test_signs():
    x = torch.randn(1000) * 5
    assert (logits_to_reward(x, "gail") >= 0).all()
    assert (logits_to_reward(x, "log_d") <= 0).all()


def test_unknown_form():
    with pytest.raises(ValueError, match="Unknown reward form"):
        logits_to_reward(torch.zeros(1), "wasserstein")
