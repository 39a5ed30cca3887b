"""Collection on Ray (``collector.backend=ray``): env factories, weight pushes, worker errors, whole runs.

The Ray tests need the ``ray`` extra and run a local Ray runtime bound to loopback
(``start_ray`` checks the node's address; the tests check the listening sockets).
The weight-sync process group's address is the host name's address, so they are
skipped where that is not a loopback address: they never contact another one.
"""

from __future__ import annotations

import json
import os
import pickle
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from test_examples import TINY
from torchrl.envs import Compose, Transform

from torchrl_lapal.envs import LatentActionTransform, make_base_env
from torchrl_lapal.modules import ActionCVAE
from torchrl_lapal.modules.sac import make_sac_actor
from torchrl_lapal.trainers.configs import CollectorConfig, LapalSACConfig
from torchrl_lapal.trainers.distributed import EnvFactory, RayOptions, worker_seeds

ROOT = Path(__file__).resolve().parents[1]
ENV = "ArmReach-3"


def _parts(seed=0, env=ENV):
    """A small CVAE, its transform and a latent actor for ``env`` (ArmReach-3)."""
    torch.manual_seed(seed)
    base = make_base_env(env, num_envs=2, seed=0)
    spec = base.action_spec[0]
    obs_dim = base.observation_spec["observation"].shape[-1]
    cvae = ActionCVAE(
        obs_dim,
        spec.shape[-1],
        latent_dim=2,
        num_cells=(16,),
        action_low=spec.space.low,
        action_high=spec.space.high,
    ).eval()
    cvae.requires_grad_(False)
    transform = LatentActionTransform(cvae)
    actor = make_sac_actor(obs_dim, transform.transform_action_spec(spec.clone()), num_cells=(16,))
    return cvae, transform, actor, obs_dim


def test_env_factory_pickles_and_decodes_on_its_own_copy():
    cvae, transform, actor, _ = _parts()
    factory = pickle.loads(pickle.dumps(EnvFactory(ENV, num_envs=2, seed=4, transform=transform)))
    env = factory()
    with torch.no_grad():
        data = env.rollout(5, actor)
        expected = cvae.decode(data["observation"], data["action"])
    assert data["next", "env_action"].shape == (2, 5, 3)
    torch.testing.assert_close(data["next", "env_action"], expected)
    # The worker's CVAE is a copy: the learner's can change without touching it.
    assert env.lapal_transform.cvae is not cvae


def test_env_factory_finds_the_transform_inside_a_gymnasium_envs_compose():
    # A base env that is itself a TransformedEnv (gymnasium envs) is unwrapped into one
    # Compose with the latent transform last; the handle still names it.
    _, transform, actor, _ = _parts(env="HalfCheetah-v5")
    env = EnvFactory("HalfCheetah-v5", num_envs=2, seed=0, transform=transform)()
    assert isinstance(env.transform, Compose) and env.transform[-1] is env.lapal_transform
    with torch.no_grad():
        data = env.rollout(3, actor)
    assert data["next", "env_action"].shape == (2, 3, 6)


def test_worker_seeds_differ_and_worker_zero_matches_the_local_seed():
    seeds = worker_seeds(7, 4)
    assert seeds[0] == 7 and len(set(seeds)) == 4
    first = [EnvFactory(ENV, num_envs=2, seed=s)().reset()["observation"] for s in seeds[:2]]
    assert not torch.equal(first[0], first[1])


def test_ray_options_are_checked_and_resources_explicit():
    with pytest.raises(ValueError, match="workers"):
        RayOptions(workers=0)
    with pytest.raises(ValueError, match=r"collector\.ray_worker_cpus"):
        CollectorConfig(ray_worker_cpus=0)
    with pytest.raises(ValueError, match=r"collector\.backend"):
        CollectorConfig(backend="spark")
    with pytest.raises(ValueError, match="device=cpu"):
        LapalSACConfig(device="cuda", collector=CollectorConfig(backend="ray"))
    remote = RayOptions(worker_cpus=0.5, worker_memory_gb=0.5).remote_config()
    assert remote == {"num_cpus": 0.5, "num_gpus": 0, "memory": 2**29}
    local = RayOptions(workers=3).init_config()
    assert local["_node_ip_address"] == "127.0.0.1" and local["num_cpus"] == 3
    assert local["object_store_memory"] == 2**28
    assert RayOptions(address="10.0.0.1:6379").init_config()["address"] == "10.0.0.1:6379"


# ---- with a Ray runtime --------------------------------------------------------------------

try:
    import ray
except ImportError:  # the ray extra is not installed
    ray = None


def _loopback_host() -> bool:
    try:
        return socket.gethostbyname(socket.gethostname()).startswith("127.")
    except OSError:
        return False


needs_loopback = pytest.mark.skipif(
    ray is None or not _loopback_host(),
    reason="needs the ray extra, and a host name that resolves to loopback (the weight-sync "
    "process group listens on that address)",
)


@pytest.fixture(scope="module")
def runtime():
    """One local runtime for this module (collectors use it as it is and leave it running)."""
    from torchrl_lapal.trainers.distributed import start_ray

    started = start_ray(RayOptions(workers=2, object_store_gb=0.1))
    yield
    if started:
        ray.shutdown()


def _descendants(pid: int) -> set[int]:
    """The processes started (directly or not) by ``pid``: the Ray runtime and its workers."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            children.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(entry.name))
    found, todo = set(), list(children.get(pid, []))
    while todo:
        p = todo.pop()
        found.add(p)
        todo.extend(children.get(p, []))
    return found


def _listening_addresses(pids: set[int]) -> set[str]:
    """Local addresses of the listening TCP sockets that processes ``pids`` hold."""
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True).stdout
    addresses = set()
    for line in out.splitlines():
        fields = line.split()
        if len(fields) >= 6 and any(f"pid={p}," in fields[5] for p in pids):
            addresses.add(fields[3].rsplit(":", 1)[0].removeprefix("[::ffff:").rstrip("]"))
    return addresses


def _collection(actor, transform, *, workers=2, total_frames=256, decoder_of=None, sync_every=10):
    """The Ray collection of a ``collector`` config group: the path the example scripts take."""
    from torchrl_lapal.trainers.configs import CollectorConfig
    from torchrl_lapal.trainers.loop import collector_from_config

    cfg = CollectorConfig(
        backend="ray",
        ray_workers=workers,
        ray_decoder_sync_every=sync_every,
        num_envs=2,
        frames_per_batch=32,
        init_random_frames=0,
        total_frames=total_frames,
    )
    return collector_from_config(
        cfg, ENV, actor, seed=0, frames=0, resumed=False, transform=transform, decoder_of=decoder_of
    )


def _equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@needs_loopback
def test_ray_listens_on_loopback_only(runtime):
    # The runtime's processes and the workers (with weight sync connected) are all
    # descendants of this process; none may listen beyond loopback. (The learner's own
    # weight-sync store listens in this process, at the host name's address: loopback
    # here, or these tests are skipped.)
    _, transform, actor, _ = _parts()
    collection = _collection(actor, transform)
    try:
        assert {node["NodeManagerAddress"] for node in ray.nodes()} == {"127.0.0.1"}
        if subprocess.run(["ss", "-V"], capture_output=True).returncode != 0:
            pytest.skip("ss is not installed")
        addresses = _listening_addresses(_descendants(os.getpid()))
        assert addresses, "no listening socket found for the Ray processes"
        assert addresses <= {"127.0.0.1"}, addresses
    finally:
        collection.shutdown()


@needs_loopback
def test_worker_policy_weights_follow_the_learner_after_a_push(runtime):
    _, transform, actor, _ = _parts()
    collection = _collection(actor, transform)
    try:
        learner = actor.state_dict()
        workers = collection.map_fn("policy.state_dict")
        assert all(_equal(w, learner) for w in workers)  # the push made at construction
        with torch.no_grad():
            for p in actor.parameters():
                p.add_(0.5)
        workers = collection.map_fn("policy.state_dict")
        assert not any(_equal(w, actor.state_dict()) for w in workers)  # not pushed yet
        collection.collector.update_policy_weights_()  # TorchRL's RayWeightSyncScheme
        workers = collection.map_fn("policy.state_dict")
        assert all(_equal(w, actor.state_dict()) for w in workers)
        # Iterating pushes to each worker once the learner has used one of its batches.
        frames = 0
        for i, batch in enumerate(collection):
            frames += batch.numel()
            if i == 0:
                with torch.no_grad():
                    for p in actor.parameters():
                        p.mul_(0.5)
            if i == 6:  # five batches later, each worker has had one used (and a push)
                workers = collection.map_fn("policy.state_dict")
                assert all(_equal(w, actor.state_dict()) for w in workers)
        assert frames == 256 and collection.batches == 8
    finally:
        collection.shutdown()


@needs_loopback
def test_workers_decode_with_the_learner_decoder_after_a_decoder_push(runtime):
    cvae, transform, actor, obs_dim = _parts()
    collection = _collection(actor, transform, decoder_of=cvae, sync_every=3)
    obs, latent = torch.randn(5, obs_dim), torch.rand(5, 2) * 2 - 1

    def decoded_on_workers():
        return collection.map_fn(
            "env.lapal_transform.cvae.decode", list_of_args=[(obs, latent)] * 2
        )

    try:
        with torch.no_grad():
            learner = cvae.decode(obs, latent)
            assert all(torch.allclose(d, learner) for d in decoded_on_workers())
            for p in cvae.decoder.parameters():
                p.mul_(1.5)
            learner = cvae.decode(obs, latent)
            assert not any(torch.allclose(d, learner) for d in decoded_on_workers())
            collection.decoder_sync.push()
            assert all(torch.allclose(d, learner) for d in decoded_on_workers())
            # Every batch collected from now on was decoded with the pushed decoder.
            batches = list(collection)
            for batch in batches:
                expected = cvae.decode(batch["observation"], batch["action"])
                torch.testing.assert_close(batch["next", "env_action"], expected)
        # The schedule: one push at construction, the one above, then one before the
        # 4th and the 7th batches (decoder_sync_every=3).
        assert len(batches) == 8 and collection.decoder_sync.pushes == 4
    finally:
        collection.shutdown()


class _Failing(EnvFactory):
    def __call__(self):
        raise ValueError("the env factory failed on the worker")


class _FailAfter(Transform):
    """Raises in the env step after ``steps`` steps (a crash in the middle of collection)."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _step(self, tensordict, next_tensordict):
        self.steps -= 1
        if self.steps < 0:
            raise RuntimeError("the worker's env broke at a step")
        return next_tensordict


@needs_loopback
@pytest.mark.parametrize("where", ["construction", "collection"])
def test_a_worker_failure_surfaces_with_its_traceback(runtime, where):
    from ray import cloudpickle  # Ray's own copy pickles what it ships

    from torchrl_lapal.trainers.distributed import RayWorkerError, make_ray_collector

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests/
    try:
        if where == "construction":
            factories = [_Failing(ENV, num_envs=2, seed=0)]
            message = "ValueError: the env factory failed on the worker"
        else:
            factories = [EnvFactory(ENV, num_envs=2, seed=0, transform=_FailAfter(40))]
            message = "RuntimeError: the worker's env broke at a step"
        with pytest.raises(RayWorkerError, match=message) as info:
            collection = make_ray_collector(
                factories,
                None,
                frames=0,
                total_frames=640,
                frames_per_batch=32,
                init_random_frames=0,
                resumed=False,
                options=RayOptions(workers=1),
            )
            try:
                for _ in collection:
                    pass
            finally:
                collection.shutdown()
        assert "Traceback (most recent call last)" in str(info.value)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


@needs_loopback
@pytest.mark.slow  # about 25 s each: collector_from_config, pushes, failures are checked above
@pytest.mark.parametrize("mode", ["task_agnostic", "task_aware"])
def test_lapal_sac_with_two_ray_workers_reaches_its_budget(tmp_path, mode):
    cmd = [
        sys.executable,
        str(ROOT / "examples" / "lapal_sac.py"),
        *TINY,
        f"mode={mode}",
        "collector.backend=ray",
        "collector.ray_workers=2",
        "collector.ray_worker_memory_gb=0.5",
        "collector.ray_object_store_gb=0.1",
        "collector.ray_decoder_sync_every=2",
        f"run.dir={tmp_path}",
        "run.name=run",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=500, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["env_frames"] == 512
    assert summary["collector"] == "ray (local runtime): 2 workers x 4 envs"
    rows = (tmp_path / "run" / "eval.csv").read_text().strip().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [0, 256, 512]


@needs_loopback
@pytest.mark.slow  # about 20 s; the collector_from_config path is checked above
def test_train_expert_with_two_ray_workers_reaches_its_budget(tmp_path):
    from test_train_expert import _expert_script

    proc = _expert_script(
        tmp_path,
        "collector.total_frames=800",
        "collector.backend=ray",
        "collector.ray_workers=2",
        "collector.ray_worker_memory_gb=0.5",
        "collector.ray_object_store_gb=0.1",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    meta = json.loads((tmp_path / "expert" / "expert.json").read_text())
    assert meta["training_frames"] == 800
    rows = (tmp_path / "expert" / "eval.csv").read_text().strip().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [400, 800]
