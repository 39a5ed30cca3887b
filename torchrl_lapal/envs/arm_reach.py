"""``ArmReach``: a batched planar N-joint reaching task with an analytic expert.

The arm has ``N`` revolute joints in the plane, links of lengths ``l_i`` (summing
to ``1`` by default) and its base at the origin. Actions are joint velocities in
``[-1, 1]^N``, integrated as ``q <- q + dt * max_joint_speed * a``. Each episode
starts at a home pose (every joint bent by ``pi / N``) plus ``U(-init_range,
init_range)`` noise and draws a goal at a radius in ``[0.2, 0.9]`` of the arm's
reach; it lasts ``horizon`` steps (truncation only, no termination).

Reward, per step: ``r = -||goal - ee(q)||_2 / reach`` (distance of the end
effector to the goal, in units of the arm's reach). Over 50 steps at N = 10 a
uniform random policy gets about ``-36``, the deterministic expert about
``-3.8`` (the README lists measured values for N = 2, 10, 30).

The expert, :class:`ArmReachExpert`, is damped least-squares inverse kinematics:
``a = J^T (J J^T + lambda^2 I)^{-1} dx`` for a desired end-effector step ``dx``
toward the goal, rescaled into the action box. Every expert action lies in the
row space of the 2 x N Jacobian: a 2-D, state-dependent subspace of the N-D
action space, which is exactly the structure a latent action model should find.
"""

from __future__ import annotations

import math
import secrets

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

__all__ = ["ArmReachEnv", "ArmReachExpert", "arm_kinematics"]


def arm_kinematics(
    q: torch.Tensor, link_lengths: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """End-effector position and Jacobian of a planar serial arm.

    Args:
        q (Tensor): joint angles, shape ``[..., N]``.
        link_lengths (Tensor): link lengths, shape ``[N]``.

    Returns:
        ``(ee, jac)`` with shapes ``[..., 2]`` and ``[..., 2, N]``.

    Examples:
        >>> import torch
        >>> ee, jac = arm_kinematics(torch.zeros(3), torch.ones(3))
        >>> ee
        tensor([3., 0.])
        >>> jac[1]
        tensor([3., 2., 1.])
    """
    theta = torch.cumsum(q, dim=-1)
    cx = link_lengths * torch.cos(theta)
    cy = link_lengths * torch.sin(theta)
    ee = torch.stack([cx.sum(-1), cy.sum(-1)], dim=-1)
    # d ee / d q_j sums the contributions of links j..N-1: reverse cumulative sums.
    jx = -torch.flip(torch.cumsum(torch.flip(cy, [-1]), -1), [-1])
    jy = torch.flip(torch.cumsum(torch.flip(cx, [-1]), -1), [-1])
    return ee, torch.stack([jx, jy], dim=-2)


class ArmReachEnv(EnvBase):
    """Batched planar N-joint reaching task, in torch.

    Observation (``2N + 6``): ``cos q``, ``sin q``, end-effector position, goal,
    goal minus end effector. Action: joint velocities in ``[-1, 1]^N``.

    Args:
        num_joints (int, optional): number of joints ``N``. Defaults to ``10``.

    Keyword Args:
        batch_size (torch.Size or sequence of int, optional): number of parallel arms.
            Defaults to ``()`` (a single arm).
        link_lengths (sequence of float, optional): link lengths. Defaults to equal
            links summing to 1.
        horizon (int, optional): episode length. Defaults to ``50``.
        dt (float, optional): integration step. Defaults to ``0.1``.
        max_joint_speed (float, optional): joint speed at ``|a| = 1`` in rad/s.
            Defaults to ``1.0``.
        init_range (float, optional): initial joint angles are ``home + U(-init_range, init_range)``,
            where ``home`` bends every joint by ``pi / N`` (a half-circle arc, away from
            singularities). ``init_range=pi`` draws uniform random angles. Defaults to ``0.5``.
        device (torch.device, optional): device of the state. Defaults to CPU.
        seed (int, optional): seed of the env's own generator.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = ArmReachEnv(4, batch_size=[3], seed=0)
        >>> check_env_specs(env)
        >>> td = env.rollout(5)
        >>> td["next", "reward"].shape
        torch.Size([3, 5, 1])
    """

    def __init__(
        self,
        num_joints: int = 10,
        *,
        batch_size: torch.Size | tuple[int, ...] | list[int] = (),
        link_lengths: list[float] | tuple[float, ...] | None = None,
        horizon: int = 50,
        dt: float = 0.1,
        max_joint_speed: float = 1.0,
        init_range: float = 0.5,
        device: torch.device | str | None = None,
        seed: int | None = None,
    ) -> None:
        if num_joints < 1:
            raise ValueError(f"num_joints must be >= 1, got {num_joints}")
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        super().__init__(device=device or "cpu", batch_size=torch.Size(batch_size))
        if link_lengths is None:
            link_lengths = [1.0 / num_joints] * num_joints
        if len(link_lengths) != num_joints or min(link_lengths) <= 0:
            raise ValueError(
                f"link_lengths must hold {num_joints} positive values, got {list(link_lengths)}"
            )
        self.num_joints = num_joints
        self.horizon = horizon
        self.dt = dt
        self.max_joint_speed = max_joint_speed
        self.init_range = init_range
        home = torch.full((num_joints,), math.pi / num_joints, device=self.device)
        home[0] = 0.0
        self.home = home
        self.link_lengths = torch.as_tensor(link_lengths, dtype=torch.float32, device=self.device)
        self.reach = float(self.link_lengths.sum())
        bs = self.batch_size
        self.observation_spec = Composite(
            observation=Unbounded(shape=(*bs, 2 * num_joints + 6), device=self.device),
            shape=bs,
            device=self.device,
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(*bs, num_joints), device=self.device)
        self.reward_spec = Unbounded(shape=(*bs, 1), device=self.device)
        self.done_spec = Composite(
            done=Bounded(False, True, shape=(*bs, 1), dtype=torch.bool, device=self.device),
            terminated=Bounded(False, True, shape=(*bs, 1), dtype=torch.bool, device=self.device),
            truncated=Bounded(False, True, shape=(*bs, 1), dtype=torch.bool, device=self.device),
            shape=bs,
            device=self.device,
        )
        self._q = torch.zeros(*bs, num_joints, device=self.device)
        self._goal = torch.zeros(*bs, 2, device=self.device)
        self._t = torch.zeros(bs, dtype=torch.long, device=self.device)
        self.rng = torch.Generator(device=self.device)
        self._set_seed(seed)

    def _set_seed(self, seed: int | None) -> None:
        # secrets, not torch.seed(): the latter would re-seed torch's global generator.
        self.rng.manual_seed(int(seed) if seed is not None else secrets.randbits(63))

    def _observation(self) -> torch.Tensor:
        ee, _ = arm_kinematics(self._q, self.link_lengths)
        return torch.cat(
            [torch.cos(self._q), torch.sin(self._q), ee, self._goal, self._goal - ee], dim=-1
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        bs = self.batch_size
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():  # noqa: SIM118 - TensorDict has no __contains__
            mask = tensordict.get("_reset").reshape(bs)
        if mask is None:
            mask = torch.ones(bs, dtype=torch.bool, device=self.device)
        n = int(mask.sum())
        if n:
            u = torch.rand(n, self.num_joints + 2, generator=self.rng, device=self.device)
            self._q[mask] = self.home + (u[:, : self.num_joints] * 2 - 1) * self.init_range
            radius = self.reach * (0.2 + 0.7 * u[:, -2])
            angle = (u[:, -1] * 2 - 1) * math.pi
            self._goal[mask] = torch.stack(
                [radius * torch.cos(angle), radius * torch.sin(angle)], -1
            )
            self._t[mask] = 0
        false = torch.zeros(*bs, 1, dtype=torch.bool, device=self.device)
        return TensorDict(
            {
                "observation": self._observation(),
                "done": false,
                "terminated": false.clone(),
                "truncated": false.clone(),
            },
            batch_size=bs,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").clamp(-1.0, 1.0).to(self._q.dtype)
        self._q = self._q + self.dt * self.max_joint_speed * action
        self._t = self._t + 1
        obs = self._observation()
        dist = (self._goal - obs[..., 2 * self.num_joints : 2 * self.num_joints + 2]).norm(dim=-1)
        truncated = (self._t >= self.horizon).unsqueeze(-1)
        return TensorDict(
            {
                "observation": obs,
                "reward": (-dist / self.reach).unsqueeze(-1),
                "done": truncated,
                "terminated": torch.zeros_like(truncated),
                "truncated": truncated.clone(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )


class ArmReachExpert(nn.Module):
    """Damped least-squares IK expert for :class:`ArmReachEnv`, read from the observation.

    Args:
        link_lengths (Tensor or sequence of float): the arm's link lengths.

    Keyword Args:
        gain (float, optional): fraction of the remaining error the end effector is
            asked to cover each step. Defaults to ``0.3``.
        damping (float, optional): damping ``lambda`` of the least-squares solve.
            Defaults to ``0.05``.
        dt (float, optional): the env's ``dt``. Defaults to ``0.1``.
        max_joint_speed (float, optional): the env's ``max_joint_speed``. Defaults to ``1.0``.
        noise_std (float, optional): std of Gaussian noise added to the desired
            end-effector step, in units of the arm's reach. Noisy demonstrations vary
            *within* the 2-D task subspace, so a CVAE must use its latent to
            reconstruct them (a deterministic expert's action is a function of the
            state alone). Defaults to ``0`` (deterministic).

    Examples:
        >>> from tensordict.nn import TensorDictModule
        >>> env = ArmReachEnv(10, batch_size=[16], seed=0)
        >>> expert = TensorDictModule(ArmReachExpert(env.link_lengths), ["observation"], ["action"])
        >>> td = env.rollout(50, expert)
        >>> bool(td["next", "reward"][:, -1].mean() > -0.05)  # within 5% of the reach at the end
        True
    """

    link_lengths: torch.Tensor

    def __init__(
        self,
        link_lengths: torch.Tensor | list[float] | tuple[float, ...],
        *,
        gain: float = 0.3,
        damping: float = 0.05,
        dt: float = 0.1,
        max_joint_speed: float = 1.0,
        noise_std: float = 0.0,
    ) -> None:
        super().__init__()
        self.register_buffer("link_lengths", torch.as_tensor(link_lengths, dtype=torch.float32))
        self.noise_std = noise_std * float(self.link_lengths.sum())
        self.gain = gain
        self.damping = damping
        self.step_scale = dt * max_joint_speed

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        n = self.link_lengths.numel()
        obs = observation.to(self.link_lengths.dtype)
        q = torch.atan2(obs[..., n : 2 * n], obs[..., :n])
        error = obs[..., 2 * n + 4 : 2 * n + 6]
        _, jac = arm_kinematics(q, self.link_lengths)
        jjt = jac @ jac.transpose(-1, -2)
        eye = torch.eye(2, dtype=obs.dtype, device=obs.device)
        dx = self.gain * error
        if self.noise_std > 0:
            dx = dx + self.noise_std * torch.randn_like(dx)
        dx = dx.unsqueeze(-1)
        dq = (jac.transpose(-1, -2) @ torch.linalg.solve(jjt + self.damping**2 * eye, dx)).squeeze(
            -1
        )
        action = dq / self.step_scale
        # A uniform rescale keeps the action inside the Jacobian's row space.
        scale = action.abs().amax(-1, keepdim=True).clamp_min(1.0)
        return (action / scale).to(observation.dtype)
