"""robosuite Door as a gymnasium env, in the setting of the LAPAL paper (robosuite 1.3's defaults).

The paper's manipulation task is robosuite's ``Door`` with the arm controller robosuite
1.3 used by default: joint velocities for the 7 arm joints plus a gripper command, 8
actions in ``[-1, 1]``, and a 46-dim state in 1.3's key order::

    object (14): door_pos, handle_pos, door_to_eef_pos, handle_to_eef_pos, hinge_qpos, handle_qpos
    robot (32):  joint_pos_cos, joint_pos_sin, joint_vel, eef_pos, eef_quat, gripper_qpos, gripper_qvel

robosuite 1.5.2 emits 64 dims by default (its proprio adds joint positions, accelerations
and a second quaternion) and its ``JOINT_VELOCITY`` arm controller fails at construction
(it assigns the read-only ``Controller.torque_compensation``). :class:`DoorEnv` builds the
1.3 state itself and drives the arm with :class:`JointVelocityController`, a subclass that
keeps the gravity-compensation switch under its own name. The subclass is reached through
a composite controller registered under its own type name
(``"LAPAL_JOINT_VELOCITY"``), so robosuite's own ``JOINT_VELOCITY`` and ``BASIC``
are left as they are for every other user of the process.

Compared with ``robosuite.wrappers.GymWrapper``, :class:`DoorEnv`

* reports the horizon as ``truncated`` (SAC bootstraps there), never as ``terminated``;
* seeds robosuite 1.5's own generators (``env.rng`` and the door placement sampler's) on a
  seeded reset, so two resets with one seed start from the same state;
* needs no h5py, and uses ``hard_reset=False`` (a reset costs ~2 ms instead of ~250 ms).

The ids ``Door-Panda-v0``, ``Door-Sawyer-v0`` and ``Door-IIWA-v0`` are registered with
gymnasium when :mod:`torchrl_lapal.envs` is imported, so ``env=Door-Panda-v0`` works
wherever a gymnasium id does. The episode lasts ``horizon`` steps (default 500: a good
policy opens the door in under ~150; the paper used 1000). The door counts as open
(robosuite's ``_check_success``) when its hinge angle exceeds 0.3 rad; it is observation
entry 12, which :func:`door_opened` reads.

IIWA ships with a 6-joint Robotiq gripper (6 + 6 gripper state entries); here it gets the
Rethink two-finger gripper of the Sawyer by default so that the three arms share the
46-dim state and the 8-dim action, which a latent policy moved from one arm to another
needs.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium
import numpy as np
import torch

__all__ = [
    "DOOR_ARMS",
    "DOOR_HORIZON",
    "DOOR_OBSERVATION_KEYS",
    "DoorEnv",
    "door_opened",
    "is_door",
    "register_door_envs",
]

#: The 7-joint arms registered as ``Door-<arm>-v0``, with their default gripper here.
DOOR_ARMS = {"Panda": "default", "Sawyer": "default", "IIWA": "RethinkGripper"}
#: Default episode length (env steps at 20 Hz).
DOOR_HORIZON = 500
#: robosuite 1.3's ``object-state`` then ``robot0_proprio-state`` order (46 dims).
DOOR_OBSERVATION_KEYS = (
    "door_pos",
    "handle_pos",
    "door_to_eef_pos",
    "handle_to_eef_pos",
    "hinge_qpos",
    "handle_qpos",
    "robot0_joint_pos_cos",
    "robot0_joint_pos_sin",
    "robot0_joint_vel",
    "robot0_eef_pos",
    "robot0_eef_quat",
    "robot0_gripper_qpos",
    "robot0_gripper_qvel",
)
#: Observation index of the door's hinge angle and robosuite's "door open" threshold (rad).
HINGE_INDEX, OPEN_ANGLE = 12, 0.3
#: The paper's arm controller: robosuite 1.3's default joint-velocity controller, with the
#: gain this project's reference gives for it (kp 0.03, scaled per joint by the actuator's
#: torque range). robosuite 1.5.2's own ``joint_velocity.json`` has kp 3.0 (``arm_kp=3.0``).
JOINT_VELOCITY_DEFAULTS = {
    "type": "JOINT_VELOCITY",
    "input_max": 1,
    "input_min": -1,
    "output_max": 0.5,
    "output_min": -0.5,
    "kp": 0.03,
    "velocity_limits": [-1, 1],
    "interpolation": None,
    "ramp_ratio": 0.2,
}
_COMPOSITE_TYPE = "LAPAL_JOINT_VELOCITY"


def is_door(env_name: str) -> bool:
    """Whether ``env_name`` is one of the registered ``Door-<arm>-v0`` ids."""
    return env_name in {f"Door-{arm}-v0" for arm in DOOR_ARMS}


def door_opened(observation: torch.Tensor) -> torch.Tensor:
    """Whether the door is open (hinge angle above 0.3 rad) in a batch of Door observations.

    Examples:
        >>> obs = torch.zeros(2, 46)
        >>> obs[1, 12] = 0.5
        >>> door_opened(obs).tolist()
        [False, True]
    """
    return observation[..., HINGE_INDEX] > OPEN_ANGLE


def _controller_classes():
    """Builds (once) the fixed joint-velocity controller and the composite controller using it."""
    global JointVelocityController, _CompositeController
    if _CompositeController is not None:
        return JointVelocityController, _CompositeController
    from robosuite.controllers.composite.composite_controller import (
        REGISTERED_COMPOSITE_CONTROLLERS_DICT,
        CompositeController,
    )
    from robosuite.controllers.parts.controller import Controller
    from robosuite.controllers.parts.controller_factory import controller_factory
    from robosuite.controllers.parts.generic.joint_vel import (
        JointVelocityController as RobosuiteJointVelocity,
    )

    class _JointVelocity(RobosuiteJointVelocity):
        """robosuite's joint-velocity PID controller, constructible in 1.5.2.

        robosuite 1.5.2's ``__init__`` stores its ``use_torque_compensation`` flag in
        ``self.torque_compensation``, which ``Controller`` defines as a read-only property
        (the gravity torques), so construction raises ``AttributeError``. Here the flag
        lives in ``gravity_compensation`` and the property keeps its meaning.
        """

        @property
        def torque_compensation(self):
            return Controller.torque_compensation.fget(self)

        @torque_compensation.setter
        def torque_compensation(self, flag):
            self.gravity_compensation = bool(flag)

        def run_controller(self):
            if self.goal_vel is None:
                self.set_goal(np.zeros(self.joint_dim))
            self.update()
            if self.interpolator is not None:
                self.current_vel = self.interpolator.get_interpolated_goal()
            else:
                self.current_vel = np.array(self.goal_vel)
            err = self.current_vel - self.joint_vel
            self.derr_buf.push(err - self.last_err)
            self.last_err = err
            if not self.saturated:  # anti-windup: integrate only while the torques fit
                self.summed_err += err
            torques = self.kp * err + self.ki * self.summed_err + self.kd * self.derr_buf.average
            if self.gravity_compensation:
                torques = torques + self.torque_compensation
            self.torques = self.clip_torques(torques)
            self.saturated = bool(np.any(self.torques != torques))
            Controller.run_controller(self)
            return self.torques

    class _Composite(CompositeController):
        """robosuite's ``BASIC`` composite controller, with :class:`_JointVelocity` arms."""

        name = _COMPOSITE_TYPE

        def _init_controllers(self):
            for part, params in self.part_controller_config.items():
                if part in ("right", "left") and params["type"] == "JOINT_VELOCITY":
                    if params.get("interpolation") is not None:
                        raise ValueError("the Door arm controller runs without interpolation")
                    self.part_controllers[part] = _JointVelocity(interpolator=None, **params)
                else:
                    self.part_controllers[part] = controller_factory(
                        part_name=part, controller_type=params["type"], controller_params=params
                    )

    # A new key: robosuite's own controller types are untouched.
    REGISTERED_COMPOSITE_CONTROLLERS_DICT[_COMPOSITE_TYPE] = _Composite
    JointVelocityController, _CompositeController = _JointVelocity, _Composite
    return _JointVelocity, _Composite


# Built on first use (robosuite is imported lazily): the fixed controller and its composite.
JointVelocityController: Any = None
_CompositeController: Any = None


def door_controller_config(
    robot: str, arm_controller: str = "JOINT_VELOCITY", *, arm_kp: float | None = None
) -> dict:
    """The composite controller config for ``robot``: ``arm_controller`` on the arm, GRIP gripper.

    ``JOINT_VELOCITY`` uses :data:`JOINT_VELOCITY_DEFAULTS`; ``JOINT_POSITION`` and
    ``JOINT_TORQUE`` use robosuite 1.5.2's configs. ``arm_kp`` replaces the arm's gain.
    """
    from robosuite.controllers import load_composite_controller_config, load_part_controller_config

    config = load_composite_controller_config(controller="BASIC", robot=robot)
    gripper = config["body_parts"]["right"]["gripper"]
    if arm_controller == "JOINT_VELOCITY":
        _controller_classes()
        arm = copy.deepcopy(JOINT_VELOCITY_DEFAULTS)
        config["type"] = _COMPOSITE_TYPE
    elif arm_controller in ("JOINT_POSITION", "JOINT_TORQUE"):
        arm = load_part_controller_config(default_controller=arm_controller)
    else:
        raise ValueError(
            f"arm_controller must be JOINT_VELOCITY, JOINT_POSITION or JOINT_TORQUE, "
            f"got {arm_controller!r}"
        )
    if arm_kp is not None:
        arm["kp"] = float(arm_kp)
    arm["gripper"] = gripper
    config["body_parts"] = {"right": arm}
    return config


class DoorEnv(gymnasium.Env):
    """robosuite ``Door`` with a 7-joint arm, 46-dim state, 8 joint-space actions.

    Args:
        robot: ``"Panda"``, ``"Sawyer"`` or ``"IIWA"`` (any single 7-joint arm robosuite ships).

    Keyword Args:
        horizon: episode length; the last step is reported as ``truncated``.
        arm_controller: ``"JOINT_VELOCITY"`` (default, the paper's), ``"JOINT_POSITION"``
            or ``"JOINT_TORQUE"``.
        arm_kp: the arm controller's gain instead of its default (joint velocity:
            0.03, scaled per joint by the actuator's torque range, as robosuite does).
        gripper: robosuite gripper name, or ``"default"`` for the robot's own.
        reward_shaping: robosuite's shaped reward (default) or the sparse one.
        render_camera: camera of :meth:`render` (``render_mode="rgb_array"``).
        render_size: ``(height, width)`` of rendered frames.

    The ``info`` of each step holds ``success`` (the door is open).

    Examples:
        >>> env = DoorEnv("Panda")  # doctest: +SKIP
        >>> env.observation_space.shape, env.action_space.shape  # doctest: +SKIP
        ((46,), (8,))
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        robot: str = "Panda",
        *,
        horizon: int = DOOR_HORIZON,
        arm_controller: str = "JOINT_VELOCITY",
        arm_kp: float | None = None,
        gripper: str = "default",
        reward_shaping: bool = True,
        render_mode: str | None = None,
        render_camera: str = "frontview",
        render_size: tuple[int, int] = (256, 256),
    ) -> None:
        import robosuite

        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.robot, self.horizon, self.render_mode = robot, int(horizon), render_mode
        self.render_camera, self.render_size = render_camera, tuple(render_size)
        self._env = robosuite.make(
            "Door",
            robots=robot,
            gripper_types=gripper,
            controller_configs=door_controller_config(robot, arm_controller, arm_kp=arm_kp),
            reward_shaping=reward_shaping,
            use_camera_obs=False,
            has_renderer=False,
            has_offscreen_renderer=render_mode is not None,
            horizon=self.horizon,
            ignore_done=True,  # the horizon is ours to report, as a truncation
            hard_reset=False,
        )
        low, high = self._env.action_spec
        self.action_space = gymnasium.spaces.Box(low.astype(np.float32), high.astype(np.float32))
        obs = self._observation(self._env.reset())
        if obs.shape != (46,):
            raise ValueError(
                f"Door with {robot} and gripper {gripper!r} gives a {obs.shape[0]}-dim state, "
                "not 46: pick a two-finger gripper (gripper='RethinkGripper' or 'PandaGripper')"
            )
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (46,), np.float32)
        self._t = 0

    @staticmethod
    def _observation(obs: dict) -> np.ndarray:
        return np.concatenate(
            [np.atleast_1d(obs[k]) for k in DOOR_OBSERVATION_KEYS], dtype=np.float32
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts an episode; with ``seed``, from the state that seed always gives."""
        super().reset(seed=seed)
        if seed is not None:
            # robosuite 1.5 draws the initial joint noise from env.rng and the door's pose
            # from its placement sampler's own rng: seed both.
            joints, placement = np.random.SeedSequence(seed).spawn(2)
            self._env.rng = np.random.default_rng(joints)
            sampler = getattr(self._env, "placement_initializer", None)
            if sampler is not None:
                sampler.rng = np.random.default_rng(placement)
        self._t = 0
        return self._observation(self._env.reset()), {}

    def step(self, action):
        """One 20 Hz control step: ``(state, shaped reward, False, truncated, {"success": ...})``."""
        obs, reward, _, _ = self._env.step(np.asarray(action, dtype=np.float64))
        self._t += 1
        observation = self._observation(obs)
        info = {"success": bool(observation[HINGE_INDEX] > OPEN_ANGLE)}
        return observation, float(reward), False, self._t >= self.horizon, info

    def render(self):
        """The ``render_camera`` view as an ``(height, width, 3)`` uint8 array."""
        if self.render_mode != "rgb_array":
            raise RuntimeError("make the env with render_mode='rgb_array' to render")
        height, width = self.render_size
        frame = self._env.sim.render(camera_name=self.render_camera, height=height, width=width)
        return frame[::-1]  # MuJoCo renders bottom-up

    def close(self):
        """Releases robosuite's simulation."""
        self._env.close()


def register_door_envs() -> None:
    """Registers ``Door-<arm>-v0`` for each arm of :data:`DOOR_ARMS` with gymnasium (idempotent)."""
    for arm, gripper in DOOR_ARMS.items():
        env_id = f"Door-{arm}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                entry_point="torchrl_lapal.envs.door:DoorEnv",
                kwargs={"robot": arm, "gripper": gripper},
                disable_env_checker=True,
            )
