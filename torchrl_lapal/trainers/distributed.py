"""Collection on a Ray cluster with TorchRL's ``RayCollector``: env factories, runtime, weight pushes.

Nothing here distributes anything itself. Each remote collector is TorchRL's
``Collector(backend="ray")`` worker. It builds its env from a picklable :class:`EnvFactory`
(the base env, behind a copy of :class:`~torchrl_lapal.envs.LatentActionTransform` for
LAPAL), so latents are decoded on the worker and the batches it returns carry
``("next", "env_action")``. The learner keeps the replay buffer, the frozen-encoder
encoding, the discriminator and the sample-time reward relabelling; the discriminator
never ships. The policy's weights reach a worker through TorchRL's ``RayWeightSyncScheme``
each time the learner has consumed one of its batches (``update_after_each_batch``). In
task-aware mode the learner's decoder weights reach every worker every
``decoder_sync_every`` batches (:class:`DecoderSync`, through ``collector.map_fn``).

Ray is an optional dependency (``pip install "torchrl_lapal[ray]"``); importing this
module does not import it.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import re
import sys
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, Transform, TransformedEnv

from torchrl_lapal.envs.factory import make_base_env
from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.trainers.loop import collection_budget

__all__ = [
    "LOCAL_RAY_ENV",
    "DecoderSync",
    "EnvFactory",
    "RayCollection",
    "RayOptions",
    "RayWorkerError",
    "make_ray_collector",
    "start_ray",
    "worker_seeds",
    "worker_tracebacks",
]

#: Set (when unset) before a *local* Ray runtime starts: the workers it starts keep gloo
#: (TorchRL's weight transport) on the loopback interface, and Ray's usage-stats report,
#: on by default, never contacts its server.
LOCAL_RAY_ENV = {
    "GLOO_SOCKET_IFNAME": "lo0" if sys.platform == "darwin" else "lo",
    "RAY_USAGE_STATS_ENABLED": "0",
}

#: Seed offset between two workers' envs (a prime, so worker seeds do not collide with
#: the evaluation and demonstration seeds, which are offsets of 1000 and 2000).
WORKER_SEED_STRIDE = 100_003


class RayWorkerError(RuntimeError):
    """A remote collector failed; the message carries the worker's own traceback."""


@dataclass(frozen=True)
class RayOptions:
    """Where and with what the remote collectors run.

    Args:
        workers: remote collectors (Ray actors), each stepping its own envs.
        address: an existing cluster (``"auto"``, ``"<head ip>:6379"`` or
            ``"ray://<head ip>:10001"``); ``None`` starts a local Ray runtime on loopback.
        worker_cpus, worker_memory_gb: what each worker reserves (no GPU: envs step on CPUs).
        object_store_gb: the local runtime's shared-memory object store (Ray's default
            is 30% of the machine's memory); ignored with ``address``.
        decoder_sync_every: task-aware LAPAL: learner batches between two pushes of the
            decoder's weights to every worker.
    """

    workers: int = 2
    address: str | None = None
    worker_cpus: float = 1.0
    worker_memory_gb: float = 1.0
    object_store_gb: float = 0.25
    decoder_sync_every: int = 10

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.worker_cpus <= 0 or self.worker_memory_gb <= 0 or self.object_store_gb <= 0:
            raise ValueError(
                "worker_cpus, worker_memory_gb and object_store_gb must be > 0, got "
                f"{self.worker_cpus}, {self.worker_memory_gb}, {self.object_store_gb}"
            )
        if self.decoder_sync_every < 1:
            raise ValueError(f"decoder_sync_every must be >= 1, got {self.decoder_sync_every}")

    @property
    def local(self) -> bool:
        return self.address is None

    def init_config(self) -> dict:
        """``ray.init`` keyword arguments: a loopback-only local runtime, or the cluster's address."""
        if not self.local:
            return {"address": self.address, "include_dashboard": False}
        return {
            # A new runtime, even where RAY_ADDRESS or a `ray start` on this machine names one.
            "address": "local",
            "num_cpus": max(1, math.ceil(self.workers * self.worker_cpus - 1e-9)),
            "num_gpus": 0,
            "include_dashboard": False,
            "object_store_memory": int(self.object_store_gb * 2**30),
            "_node_ip_address": "127.0.0.1",
            # Each worker prints its whole collector when it starts; its errors reach the
            # learner as RayWorkerError, and its logs stay in the session folder.
            "log_to_driver": False,
        }

    def remote_config(self) -> dict:
        """``ray.remote`` resources of one worker (TorchRL's default also takes a GPU share)."""
        return {
            "num_cpus": self.worker_cpus,
            "num_gpus": 0,
            "memory": int(self.worker_memory_gb * 2**30),
        }


class EnvFactory:
    """A worker's env constructor: :func:`~torchrl_lapal.envs.make_base_env`, behind a copy of ``transform``.

    Picklable (Ray ships it to the worker): it holds the env's name and options, and
    the transform with its weights (for LAPAL, a ``LatentActionTransform`` with the
    CVAE), never an env. The env's copy of the transform is also its attribute
    ``lapal_transform``.

    Args:
        env_name: as :func:`~torchrl_lapal.envs.make_base_env` takes it.

    Keyword Args:
        num_envs, seed: the worker's envs and their seed (also the seed of the worker
            process's torch RNG).
        transform: appended to the base env (``None``: the base env as is).
        threads: torch threads of the worker process.
        base_kwargs: the rest of :func:`make_base_env`'s options.

    Examples:
        >>> import pickle
        >>> f = pickle.loads(pickle.dumps(EnvFactory("ArmReach-3", num_envs=2, seed=5)))
        >>> f().batch_size
        torch.Size([2])
    """

    def __init__(
        self,
        env_name: str,
        *,
        num_envs: int,
        seed: int,
        transform: Transform | None = None,
        threads: int = 1,
        **base_kwargs,
    ) -> None:
        self.env_name = env_name
        self.num_envs = num_envs
        self.seed = seed
        self.transform = transform
        self.threads = threads
        self.base_kwargs = base_kwargs

    def __call__(self) -> EnvBase:
        torch.set_num_threads(self.threads)
        # The worker process's own torch RNG (the policy's sampling, random actions, torch
        # envs' noise) starts from the worker's seed, not from torch's fixed default.
        torch.manual_seed(self.seed)
        env = make_base_env(
            self.env_name, num_envs=self.num_envs, seed=self.seed, **self.base_kwargs
        )
        if self.transform is not None:
            transform = copy.deepcopy(self.transform)
            env = TransformedEnv(env, transform)
            # A base env that is a TransformedEnv itself is unwrapped into one Compose, so
            # the transform's position varies: keep a handle where DecoderSync finds it.
            env.lapal_transform = transform
        return env

    def __repr__(self) -> str:
        return (
            f"EnvFactory({self.env_name!r}, num_envs={self.num_envs}, seed={self.seed}, "
            f"transform={type(self.transform).__name__ if self.transform else None})"
        )


def worker_seeds(seed: int, workers: int) -> list[int]:
    """One env seed per worker: worker 0 gets ``seed`` (the local collector's), the others differ.

    Examples:
        >>> worker_seeds(3, 3)
        [3, 100006, 200009]
    """
    return [seed + WORKER_SEED_STRIDE * i for i in range(workers)]


def _import_ray():
    try:
        import ray
    except ImportError as err:  # pragma: no cover - depends on the install
        raise ImportError(
            "collector.backend=ray needs Ray: pip install 'torchrl_lapal[ray]'"
        ) from err
    return ray


@contextlib.contextmanager
def _loopback_node(ray):
    """Ray registers a local node on loopback only while its cluster mode is off.

    Ray 2.61 reads ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER`` once, when it is imported
    (TorchRL imports it), and otherwise registers even a local ``ray.init()`` on the
    default-route interface, ignoring ``_node_ip_address``. The flag is turned off for
    the ``ray.init`` call only and restored after.
    """
    constants = ray._private.ray_constants
    if not hasattr(constants, "ENABLE_RAY_CLUSTER"):  # another Ray: start_ray checks the address
        yield
        return
    before = constants.ENABLE_RAY_CLUSTER
    constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        constants.ENABLE_RAY_CLUSTER = before


def start_ray(options: RayOptions) -> bool:
    """Connects to ``options.address`` or starts a local runtime bound to loopback.

    Returns whether this call started (and so owns) the runtime: ``False`` when Ray
    is already initialised in this process, which is then used as it is (its own
    address and settings win over ``options``). A local runtime whose node is not on
    ``127.0.0.1`` is shut down with an error. :data:`LOCAL_RAY_ENV` is set first for a
    local runtime (its processes inherit it).
    """
    ray = _import_ray()
    if ray.is_initialized():
        return False
    if not options.local:
        ray.init(**options.init_config())
        return True
    for key, value in LOCAL_RAY_ENV.items():
        os.environ.setdefault(key, value)
    with _loopback_node(ray):
        ray.init(**options.init_config())
    addresses = sorted({node["NodeManagerAddress"] for node in ray.nodes()})
    if addresses != ["127.0.0.1"]:
        ray.shutdown()
        raise RuntimeError(f"the local Ray runtime is not on loopback only: nodes at {addresses}")
    return True


def make_ray_collector(
    factories: Sequence[EnvFactory],
    policy,
    *,
    frames: int,
    total_frames: int,
    frames_per_batch: int,
    init_random_frames: int,
    resumed: bool,
    options: RayOptions,
    decoder_of: ActionCVAE | None = None,
) -> RayCollection | None:
    """TorchRL's ``RayCollector`` (one remote collector per factory) for the frames left.

    The budget rules are :func:`~torchrl_lapal.trainers.make_collector`'s
    (:func:`~torchrl_lapal.trainers.loop.collection_budget`): frames are counted in whole
    batches of ``frames_per_batch`` (each worker returns whole batches), a fresh run starts
    with ``init_random_frames`` random actions shared among the workers (rounded up to
    whole batches of each worker), a resumed one acts with its policy at once. Collection
    is asynchronous (a batch is yielded as soon as one worker has it, the others keep
    stepping) and each worker receives the policy's weights after the learner has used
    its batch. The initial weights are pushed here, before the first batch.
    ``decoder_of``: the learner's CVAE whose decoder trains (task-aware LAPAL), pushed to
    the workers every ``options.decoder_sync_every`` batches. Returns the collector in a
    :class:`RayCollection`, or ``None`` when no frames are left.
    """
    budget = collection_budget(
        frames, total_frames, frames_per_batch, init_random_frames, resumed, options.workers
    )
    if budget is None:
        return None
    ray = _import_ray()
    if len(factories) != options.workers:
        raise ValueError(f"expected {options.workers} env factories, got {len(factories)}")
    from torchrl.collectors import Collector

    frames_left, random_frames = budget  # random frames: whole batches of each worker
    since = time.time()  # worker logs older than this belong to someone else
    owns_runtime = start_ray(options)
    try:
        collector = _ray_collector(
            Collector,
            factories,
            policy,
            frames_per_batch,
            frames_left,
            random_frames,
            options,
        )
    except ray.exceptions.RayError as err:
        error = _worker_error(err, since)  # read the worker logs before the runtime goes
        _shutdown_runtime(ray, owns_runtime)
        raise error from err
    except BaseException:
        _shutdown_runtime(ray, owns_runtime)
        raise
    try:
        if policy is not None:  # the learner's current weights, before any batch
            collector.update_policy_weights_()
        sync = None
        if decoder_of is not None:
            sync = DecoderSync(collector, decoder_of, every=options.decoder_sync_every)
            sync.push()
    except BaseException as err:
        surfaced = _worker_error(err, since) if isinstance(err, ray.exceptions.RayError) else None
        collector.shutdown()
        _shutdown_runtime(ray, owns_runtime)
        if surfaced is not None:
            raise surfaced from err
        raise
    return RayCollection(collector, sync, owns_runtime=owns_runtime, since=since)


def _shutdown_runtime(ray, owned: bool) -> None:
    if owned and ray.is_initialized():
        ray.shutdown()


def _ray_collector(
    Collector, factories, policy, frames_per_batch, total_frames, random_frames, options
):
    with warnings.catch_warnings():
        # With async collection TorchRL warns that it does not synchronise the end of the
        # random frames across workers: each worker plays its share, then acts with the
        # policy, which is what an off-policy learner needs.
        warnings.filterwarnings("ignore", message="async distributed data collection")
        return Collector(
            list(factories),
            policy,
            backend="ray",
            sync=False,
            frames_per_batch=frames_per_batch,
            total_frames=total_frames,
            init_random_frames=random_frames,
            backend_options={
                "remote_configs": options.remote_config(),
                "update_after_each_batch": policy is not None,
                "collector_kwargs": {"auto_register_policy_transforms": False},
            },
        )


class DecoderSync:
    """Pushes the learner CVAE decoder's weights to every worker's ``LatentActionTransform``.

    Task-aware LAPAL trains the decoder with the policy; the workers decode latents with
    their own copy. ``__call__(batches)`` pushes when ``batches`` is a multiple of
    ``every`` (and :meth:`push` does at once). The push goes through TorchRL's
    ``collector.map_fn``, which runs after each worker's batch in progress: it is a
    synchronisation point, hence the schedule.
    """

    #: Where the decoder sits on a worker: its collector's env is the factory's
    #: ``TransformedEnv``, with its ``LatentActionTransform`` as ``lapal_transform``.
    PATH = "env.lapal_transform.cvae.decoder.load_state_dict"

    def __init__(self, collector, cvae: ActionCVAE, *, every: int) -> None:
        self.collector = collector
        self.cvae = cvae
        self.every = every
        self.pushes = 0

    def push(self) -> None:
        state = {k: v.detach().clone() for k, v in self.cvae.decoder.state_dict().items()}
        n = self.collector.num_workers
        self.collector.map_fn(self.PATH, list_of_args=[(state,)] * n)
        self.pushes += 1

    def __call__(self, batches: int) -> None:
        if batches % self.every == 0:
            self.push()


_TRACEBACK = "Traceback (most recent call last):"
_ERROR_LINE = re.compile(r"^(\w+(?:\.\w+)*(?:Error|Exception|Interrupt)): .*$", re.M)


def _first_traceback(text: str, max_chars: int) -> str | None:
    start = text.find(_TRACEBACK)
    return text[start : start + max_chars] if start >= 0 else None


def worker_tracebacks(max_chars: int = 6000, since: float = 0.0) -> list[str]:
    """The first Python traceback of each worker log of the current Ray session, newest log first.

    Only logs modified at or after ``since`` (a ``time.time()``) are read.
    """
    ray = _import_ray()
    try:
        node = ray._private.worker._global_node
        logs = node.get_logs_dir_path() if node is not None else None
    except Exception:  # a runtime already gone, or a client connection
        logs = None
    if not logs or not os.path.isdir(logs):
        return []
    names = [
        n
        for n in os.listdir(logs)
        if (
            (n.startswith("worker-") and n.endswith(".err"))
            or (n.startswith("python-core-worker-") and n.endswith(".log"))
        )
        and os.path.getmtime(os.path.join(logs, n)) >= since
    ]
    found = []
    for name in sorted(names, key=lambda n: -os.path.getmtime(os.path.join(logs, n))):
        with open(os.path.join(logs, name), errors="replace") as f:
            trace = _first_traceback(f.read(), max_chars)
        if trace is not None:
            found.append(trace)
    return found


def _error_traceback(err: BaseException, max_chars: int = 6000) -> str | None:
    """The remote traceback Ray's error carries: a task's, or the creation task's of a dead actor."""
    for candidate in (err, getattr(err, "cause", None)):
        trace = getattr(candidate, "traceback_str", None)
        if isinstance(trace, str) and trace.strip():
            return trace[:max_chars]
    return None


def _worker_error(err: BaseException, since: float = 0.0) -> RayWorkerError:
    """``err`` (Ray's report of a failed worker) with the worker's own traceback.

    Ray's error carries the remote traceback when the worker raised in a task (or in
    its constructor); when its process died instead, the traceback is read from the
    worker logs of this node written since ``since`` (a ``time.time()``; on a cluster
    the failing worker may be elsewhere: then ``ray logs`` has it).
    """
    text = str(err)
    trace = _error_traceback(err) or _first_traceback(text, 6000)
    if trace is None:
        traces = worker_tracebacks(since=since)
        trace = traces[0] if traces else None
    if trace is None:
        return RayWorkerError(
            f"a Ray collector worker (or its link to the learner) failed "
            f"({type(err).__name__}): {text[:3000]}\nNo traceback was found in the error or "
            "in this node's Ray worker logs; on a cluster, see `ray logs --help`."
        )
    cause = _ERROR_LINE.search(trace)
    head = cause.group(0) if cause else type(err).__name__
    return RayWorkerError(
        f"a Ray collector worker failed: {head}\nThe worker's own traceback:\n{trace}"
    )


class RayCollection:
    """A ``RayCollector`` as :class:`~torchrl_lapal.trainers.OffPolicyLoop` drives a collector.

    Iterating yields the collector's batches, with two additions: the decoder push of
    :class:`DecoderSync` (when given) runs between two batches, after the learner's
    updates; and a worker's failure is raised as :class:`RayWorkerError` with the
    worker's own traceback. A remote collector that fails reaches the learner as Ray's
    ``ActorDiedError`` or ``RayTaskError``, whose first line is about the actor; the
    worker's exception is in the error's remote traceback or, when its process died,
    only in the worker's log, which this reads.

    :meth:`update_policy_weights_` does nothing: the collector pushes the policy's
    weights to each worker itself once the learner has used that worker's batch
    (``update_after_each_batch``), so a push to all workers after every batch would
    only make the learner wait for the busy ones. Other attributes are the
    collector's (``num_workers``, ``map_fn``, ``remote_collectors``, ...).
    """

    def __init__(
        self,
        collector,
        decoder_sync: DecoderSync | None = None,
        *,
        owns_runtime: bool = False,
        since: float = 0.0,
    ) -> None:
        self.collector = collector
        self.since = since
        self.decoder_sync = decoder_sync
        self.owns_runtime = owns_runtime
        self.batches = 0

    def __iter__(self) -> Iterator[TensorDictBase]:
        ray = _import_ray()
        batches = iter(self.collector)
        try:
            while True:
                if self.decoder_sync is not None and self.batches:
                    self.decoder_sync(self.batches)
                try:
                    data = next(batches)
                except StopIteration:
                    return
                self.batches += 1
                yield data
        except ray.exceptions.RayError as err:
            raise _worker_error(err, self.since) from err

    def update_policy_weights_(self, *args, **kwargs) -> None:
        """Nothing: the collector pushes after each consumed batch (see the class docstring)."""

    def shutdown(self) -> None:
        """Stops the workers, and the Ray runtime if :func:`make_ray_collector` started it."""
        self.collector.shutdown()
        _shutdown_runtime(_import_ray(), self.owns_runtime)

    def __getattr__(self, name: str):
        return getattr(self.collector, name)
