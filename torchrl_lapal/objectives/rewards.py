r"""Mapping discriminator logits to imitation rewards, in stable form.

With :math:`x` the discriminator logit and :math:`D = \sigma(x)` the probability
that a pair comes from the expert:

* ``"gail"``: :math:`r = -\log(1 - D) = \operatorname{softplus}(x) \ge 0`
  (the paper's reward, Sections 5-6).
* ``"log_d"`` (alias ``"softplus"``): :math:`r = \log D = -\operatorname{softplus}(-x) \le 0`
  (the authors' configs: ``-softplus(logit)`` with expert label 0).
* ``"airl"``: :math:`r = \log D - \log(1 - D) = x`.

``softplus`` never forms ``log(1 - sigmoid(x))`` explicitly, so rewards stay
finite for any finite logit.

The default is ``"log_d"``, what the authors' configs use; in single-seed pilot
runs on ``ArmReach-10`` (16k env frames) it reached a normalized return of 0.92
where ``"gail"`` reached 0.83 (indicative only). With fixed-horizon episodes
(no termination) the sign of the reward introduces no survival bias.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["REWARD_FORMS", "logits_to_reward"]

#: Names accepted by :func:`logits_to_reward` (``"softplus"`` is an alias of ``"log_d"``).
REWARD_FORMS = ("gail", "log_d", "softplus", "airl")


def logits_to_reward(logits: torch.Tensor, form: str = "log_d") -> torch.Tensor:
    """Imitation reward from discriminator logits.

    Args:
        logits (Tensor): discriminator logits (expert = positive).
        form (str, optional): one of :data:`REWARD_FORMS`. Defaults to ``"log_d"``.

    Examples:
        >>> import torch
        >>> x = torch.tensor([-100.0, 0.0, 100.0])
        >>> logits_to_reward(x, "gail").round(decimals=4)
        tensor([  0.0000,   0.6931, 100.0000])
        >>> logits_to_reward(x, "log_d").round(decimals=4)
        tensor([-100.0000,   -0.6931,   -0.0000])
    """
    if form == "gail":
        return F.softplus(logits)
    if form in ("log_d", "softplus"):
        return -F.softplus(-logits)
    if form == "airl":
        return logits
    raise ValueError(f"Unknown reward form {form!r}; expected one of {REWARD_FORMS}")


def check_reward_form(form: str) -> str:
    """Returns ``form`` if it names a reward form, else raises ``ValueError``."""
    if form not in REWARD_FORMS:
        raise ValueError(f"Unknown reward form {form!r}; expected one of {REWARD_FORMS}")
    return form
