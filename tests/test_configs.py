"""The Hydra configs of the example scripts, and every command the README shows."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_lapal.trainers.configs import (
    DemosScriptConfig,
    ExpertConfig,
    LapalSACConfig,
    TransferConfig,
    _leaves,
    flat_config,
    register_configs,
    to_dict,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "examples" / "configs"
SCRIPTS = {
    "lapal_sac": LapalSACConfig,
    "train_expert": ExpertConfig,
    "make_demos": DemosScriptConfig,
    "transfer": TransferConfig,
}


def _compose(name: str, overrides: list[str] | None = None):
    register_configs(name, SCRIPTS[name])
    with initialize_config_dir(config_dir=str(CONFIGS), version_base=None):
        return compose(config_name=name, overrides=overrides or [])


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_yaml_values_are_the_schema_defaults(name):
    """Each script's YAML sets what its dataclass holds (apart from the env preset)."""
    composed = OmegaConf.to_container(_compose(name))
    composed.pop("hydra", None)
    schema = OmegaConf.to_container(OmegaConf.structured(SCRIPTS[name]))
    composed_env, schema_env = composed.pop("env"), schema.pop("env")
    assert composed == schema
    assert set(composed_env) == set(schema_env)


@pytest.mark.parametrize("preset", sorted(p.stem for p in (CONFIGS / "env").glob("*.yaml")))
def test_every_env_preset_composes_into_a_valid_config(preset):
    if preset == "gym":  # needs env.name
        with pytest.raises(ValueError, match=r"env\.name must be set"):
            OmegaConf.to_object(_compose("lapal_sac", ["env=gym"]))
        cfg = OmegaConf.to_object(_compose("lapal_sac", ["env=gym", "env.name=Hopper-v5"]))
        assert cfg.env.name == "Hopper-v5"
        return
    cfg = OmegaConf.to_object(_compose("lapal_sac", [f"env={preset}"]))
    assert isinstance(cfg, LapalSACConfig)
    assert cfg.env.name.split("-")[0] == preset.split("-")[0]
    if cfg.env.expert_path is None:
        return
    metadata = (ROOT / cfg.env.expert_path).with_suffix(".json")
    if preset in UNTRAINED_EXPERTS:
        assert not metadata.is_file(), f"{preset}'s expert exists: drop it from UNTRAINED_EXPERTS"
        return
    # presets name experts committed in the repository, made with the preset's own env options
    expert = json.loads(metadata.read_text())
    trained = OmegaConf.to_object(_compose("train_expert", [f"env={preset}"]))
    assert expert["env"] == trained.env.name
    assert expert.get("env_kwargs", {}) == dict(trained.env.kwargs)


#: Env presets whose expert has not been trained yet.
UNTRAINED_EXPERTS: set[str] = set()


def test_bad_values_are_refused_with_the_option_named():
    with pytest.raises(ValueError, match=r"collector\.num_envs must be > 0, got 0"):
        OmegaConf.to_object(_compose("lapal_sac", ["collector.num_envs=0"]))
    with pytest.raises(ValueError, match=r"logger\.wandb_mode must be one of"):
        OmegaConf.to_object(_compose("lapal_sac", ["logger.wandb_mode=offlne"]))
    with pytest.raises(ValueError, match=r"sac\.actor_cells must be a non-empty list"):
        OmegaConf.to_object(_compose("lapal_sac", ["sac.actor_cells=[0]"]))
    with pytest.raises(ValueError, match=r"needs sac\.loss=fast"):
        OmegaConf.to_object(_compose("lapal_sac", ["mode=task_aware", "sac.loss=torchrl"]))
    with pytest.raises(ValueError, match=r"sac\.latent_prior_weight needs sac\.loss=fast"):
        OmegaConf.to_object(
            _compose("lapal_sac", ["sac.latent_prior_weight=0.1", "sac.loss=torchrl"])
        )
    with pytest.raises(ValueError, match=r"sac\.latent_prior_weight is for algo=lapal"):
        OmegaConf.to_object(_compose("lapal_sac", ["algo=gail", "sac.latent_prior_weight=0.1"]))
    with pytest.raises(ValueError, match=r"sac\.latent_prior_weight must be >= 0"):
        OmegaConf.to_object(_compose("lapal_sac", ["sac.latent_prior_weight=-1"]))
    with pytest.raises(
        ValueError, match=r"sac\.expert_bc_weight is for algo=gail or mode=task_agnostic"
    ):
        OmegaConf.to_object(_compose("lapal_sac", ["mode=task_aware", "sac.expert_bc_weight=0.1"]))
    with pytest.raises(ValueError, match=r"gradient_penalty_space=env_action .* mode=task_aware"):
        OmegaConf.to_object(
            _compose(
                "lapal_sac",
                [
                    "discriminator.gradient_penalty=1",
                    "discriminator.gradient_penalty_space=env_action",
                ],
            )
        )
    with pytest.raises(ValueError, match=r"env_action needs discriminator\.gradient_penalty > 0"):
        OmegaConf.to_object(
            _compose(
                "lapal_sac", ["mode=task_aware", "discriminator.gradient_penalty_space=env_action"]
            )
        )
    with pytest.raises(ValueError, match=r"sac\.env_reward=true is the oracle"):
        OmegaConf.to_object(
            _compose("lapal_sac", ["sac.env_reward=true", "sac.expert_bc_weight=0.1"])
        )
    with pytest.raises(ValueError, match=r"discriminator\.gradient_penalty_space must be one of"):
        OmegaConf.to_object(_compose("lapal_sac", ["discriminator.gradient_penalty_space=latent"]))
    with pytest.raises(ValueError, match=r"cvae\.path='c' is for algo=lapal"):
        OmegaConf.to_object(_compose("lapal_sac", ["algo=gail", "cvae.path=c"]))
    with pytest.raises(ValueError, match="source_run"):
        OmegaConf.to_object(_compose("transfer"))


def test_flat_config_reads_grouped_and_flat_run_folders_alike():
    grouped = flat_config(to_dict(LapalSACConfig()))
    for key, value in (("cvae_iterations", 4000), ("disc_every_frames", 16), ("exp_name", None)):
        assert grouped[key] == value
    old = {"env": "HalfCheetah-v5", "env_kwargs": '{"a": 1}', "cvae_iterations": 7}
    assert flat_config(old) == {
        "env": "HalfCheetah-v5",
        "env_kwargs": {"a": 1},
        "cvae_iterations": 7,
    }
    assert json.loads(json.dumps(to_dict(ExpertConfig())))["sac"]["cells"] == [256, 256]


def test_a_resumed_run_older_than_an_option_keeps_its_own_behaviour():
    """A run saved before ``eval.same_episodes`` existed resumes with it off, unless told."""
    from torchrl_lapal.trainers.configs import resume_config

    saved = to_dict(LapalSACConfig(seed=3))
    del saved["eval"]["same_episodes"]  # the saved config of a run that predates the option
    assert (
        resume_config(LapalSACConfig, saved, LapalSACConfig(), safe=()).eval.same_episodes is False
    )
    new = to_dict(LapalSACConfig(seed=3))
    assert resume_config(LapalSACConfig, new, LapalSACConfig(), safe=()).eval.same_episodes is True
    asked = LapalSACConfig()
    asked.eval.same_episodes = False  # changing the protocol of a run that has one is refused
    with pytest.raises(ValueError, match=r"eval\.same_episodes \(the run has True, now False\)"):
        resume_config(LapalSACConfig, new, asked, safe=())


def test_a_saved_run_config_is_what_a_resume_continues_with(tmp_path):
    from torchrl_lapal.trainers.configs import resumed_config, save_run_config

    first = LapalSACConfig(seed=3)
    assert save_run_config(tmp_path, first).name == "config.json"
    now = LapalSACConfig()
    now.collector.total_frames = 60000  # a safe change; seed left at its default
    assert resumed_config(LapalSACConfig, tmp_path, now, safe=()) is now  # no run.resume
    now.run.name, now.run.resume = "run", True
    safe = ("collector.total_frames", "run.name", "run.resume")
    cfg = resumed_config(LapalSACConfig, tmp_path, now, safe=safe)
    assert cfg.seed == 3 and cfg.collector.total_frames == 60000  # the run's own seed
    assert resumed_config(LapalSACConfig, tmp_path / "none", now, safe=()) is now  # nothing saved
    again = save_run_config(tmp_path, cfg, resumed_at=30016)
    assert again.name == "config.resume-30016.json"  # the first session's file stays
    assert json.loads((tmp_path / "config.json").read_text())["collector"]["total_frames"] == 30000
    assert json.loads(again.read_text())["collector"]["total_frames"] == 60000
    third = save_run_config(tmp_path, cfg, resumed_at=30016)  # resumed from that frame again
    assert third.name == "config.resume-30016.2.json" and again.is_file()


# ---- the README's commands ------------------------------------------------------------------

#: Appended to every README command: a tiny budget (later overrides win in Hydra).
TINY = [
    "demos.num=4",
    "collector.total_frames=128",
    "collector.frames_per_batch=64",
    "collector.num_envs=2",
    "collector.init_random_frames=64",
    "cvae.iterations=10",
    "eval.every_frames=128",
    "eval.episodes=2",
    "env.max_episode_steps=40",
    "sac.batch_size=16",
    "sac.actor_cells=[16]",
    "sac.critic_cells=[16]",
    "compute.compile=false",
    "compute.threads=1",
    "run.progress=false",
    "logger.backend=none",
]


def bash_blocks(page: Path) -> list[str]:
    """The contents of the ```bash blocks of a Markdown page."""
    return re.findall(r"```bash\n(.*?)```", page.read_text(), flags=re.S)


def readme_commands() -> list[str]:
    """Lines starting ``python examples/`` in the README's ```bash blocks."""
    return [
        line.strip()
        for b in bash_blocks(ROOT / "README.md")
        for line in b.splitlines()
        if line.strip().startswith("python examples/")
    ]


def test_the_readme_shows_the_main_commands():
    commands = readme_commands()
    assert "python examples/lapal_sac.py" in commands
    assert any("algo=gail" in c for c in commands)
    assert any("--multirun seed=" in c for c in commands)


#: README commands whose code path other default tests already run end to end (GAIL, task-aware
#: with resume, TorchRL's SACLoss, a MuJoCo env): composed by default, run with ``-m slow``.
COVERED_ELSEWHERE = ("algo=gail", "mode=task_aware", "sac.loss=torchrl", "env=HalfCheetah")


def _script_and_overrides(command: str) -> tuple[str, list[str]]:
    argv = shlex.split(command, comments=True)
    return Path(argv[1]).stem, [a for a in argv[2:] if not a.startswith("--")]


@pytest.mark.parametrize("command", sorted(set(readme_commands())))
def test_readme_command_composes_into_a_valid_config(command):
    """Every README command, composed and checked as its script would (no training)."""
    name, overrides = _script_and_overrides(command)
    sweep = [
        o
        for o in overrides
        if "," in o.split("=", 1)[-1] and not o.split("=", 1)[-1].startswith("[")
    ]
    overrides = [o for o in overrides if o not in sweep]
    for value in [None] if not sweep else sweep[0].split("=", 1)[1].split(","):
        extra = [] if value is None else [f"{sweep[0].split('=', 1)[0]}={value}"]
        assert isinstance(OmegaConf.to_object(_compose(name, overrides + extra)), SCRIPTS[name])


def _slow_if_covered(command: str):
    if any(part in command for part in COVERED_ELSEWHERE):
        return pytest.param(command, marks=pytest.mark.slow)
    return command


@pytest.mark.parametrize("command", [_slow_if_covered(c) for c in sorted(set(readme_commands()))])
def test_readme_command_runs(command, tmp_path):
    argv = shlex.split(command, comments=True)
    if any(a.startswith("env=") and ("Cheetah" in a or "Walker" in a) for a in argv):
        pytest.importorskip("mujoco")
    argv = [sys.executable, *argv[1:], *TINY, f"run.dir={tmp_path}"]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summaries = list(tmp_path.glob("*/summary.json"))
    seeds = re.search(r"--multirun seed=([\d,]+)", command)
    assert len(summaries) == (len(seeds.group(1).split(",")) if seeds else 1)
    for path in summaries:
        assert json.loads(path.read_text())["env_frames"] >= 128


# ---- the imitation presets ------------------------------------------------------------------

IMITATION_FILES = sorted(p.stem for p in (CONFIGS / "imitation").glob("[!_]*.yaml"))
# an env preset's own file; the others, <env preset>_<variant>.yaml, are variants picked with
# imitation=<name> on top of env=<env preset>, never by env= alone
IMITATION = [p for p in IMITATION_FILES if (CONFIGS / "env" / f"{p}.yaml").is_file()]
VARIANTS = [p for p in IMITATION_FILES if p not in IMITATION]


def _values(overrides: list[str]) -> dict:
    return to_dict(OmegaConf.to_object(_compose("lapal_sac", overrides)))


@pytest.mark.parametrize("preset", IMITATION)
def test_each_imitation_preset_applies_with_its_env_and_only_there(preset):
    assert (CONFIGS / "env" / f"{preset}.yaml").is_file(), "an imitation preset with no env preset"
    with_preset = _values([f"env={preset}"])
    without = _values([f"env={preset}", "~imitation"])
    assert with_preset != without
    assert without["collector"] == _values([])["collector"]  # the default job's values
    # a command-line value still wins over the preset
    assert _values([f"env={preset}", "cvae.iterations=7"])["cvae"]["iterations"] == 7
    assert with_preset["collector"]["total_frames"] >= 1_000_000
    assert preset in (ROOT / "docs" / "presets.md").read_text()


@pytest.mark.parametrize("variant", VARIANTS)
def test_each_imitation_variant_is_its_env_preset_plus_its_own_changes(variant):
    bases = [p for p in IMITATION if variant.startswith(f"{p}_")]
    assert bases, "a variant of no env preset"
    base = max(bases, key=len)
    env, picked = (
        _leaves(_values([f"env={base}"])),
        _leaves(_values([f"env={base}", f"imitation={base}"])),
    )
    assert env == picked  # imitation=<the env's own preset> is what env= picks
    picked = _leaves(_values([f"env={base}", f"imitation={variant}"]))
    own = OmegaConf.to_container(OmegaConf.load(CONFIGS / "imitation" / f"{variant}.yaml"))
    assert isinstance(own, dict) and own.pop("defaults") == [base, "_self_"]  # on the preset
    own_keys = set(_leaves(own))
    changed = {k for k in picked if picked[k] != env.get(k)}
    assert changed and changed <= own_keys  # nothing but the variant's own keys differ
    assert f"imitation={variant}" in (ROOT / "docs" / "presets.md").read_text()


def test_the_humanoid_variants_hold_the_measured_settings():
    preset = _leaves(_values(["env=Humanoid-v5"]))
    bias = {"env.kwargs": {"terminate_when_unhealthy": True}, "discriminator.reward_form": "gail"}
    for variant, changes in (
        ("Humanoid-v5_survival", bias),
        ("Humanoid-v5_bc_survival", {**bias, "sac.expert_bc_weight": 0.5}),
    ):
        picked = _leaves(_values(["env=Humanoid-v5", f"imitation={variant}"]))
        assert {k: v for k, v in picked.items() if v != preset[k]} == changes, variant


def test_imitation_presets_hold_the_measured_settings():
    walker = _values(["env=Walker2d-v5"])
    assert walker["discriminator"]["gradient_penalty"] == 10.0
    assert (walker["collector"]["num_envs"], walker["sac"]["utd"]) == (1, 1.0)
    assert walker["env"]["kwargs"] == {"terminate_when_unhealthy": False}
    cheetah = _values(["env=HalfCheetah-v5"])
    assert (cheetah["collector"]["num_envs"], cheetah["sac"]["utd"]) == (8, 0.125)
    assert cheetah["cvae"]["iterations"] == 100_000
    assert _values(["env=Humanoid-v5"])["cvae"]["beta"] == 1e-4
    sawyer = _values(["env=Door-Sawyer-v0"])
    panda = _values(["env=Door-Panda-v0"])
    assert {k: v for k, v in sawyer.items() if k != "env"} == {
        k: v for k, v in panda.items() if k != "env"
    }
    assert sawyer["env"]["kwargs"] == {"arm_kp": 3.0} and panda["eval"]["episodes"] == 8
    # ArmReach presets keep the default job (tuned for ArmReach)
    assert _values(["env=ArmReach-30"])["collector"] == _values([])["collector"]


def benchmark_harness_commands() -> list[tuple[str, str]]:
    """``benchmarks/imitation.py run`` commands in the benchmark READMEs and the docs."""
    out = []
    pages = [*(ROOT / "benchmarks").rglob("README.md"), *(ROOT / "docs").glob("*.md")]
    for page in sorted(pages):
        for block in bash_blocks(page):
            for line in block.replace("\\\n", " ").splitlines():
                if "benchmarks/imitation.py run" in line:
                    out.append((str(page.relative_to(ROOT)), " ".join(line.split())))
    return out


@pytest.mark.parametrize(("page", "command"), benchmark_harness_commands())
def test_benchmark_commands_compose_into_valid_configs(page, command):
    """Each harness command of a README, composed for each of its algos as the harness would."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from imitation import example_command, parser

    args = parser().parse_args(shlex.split(command, comments=True)[2:])
    for algo in args.algos:
        cmd = example_command(args.env, algo, args.seeds[0], args.out, "x", args)
        assert isinstance(OmegaConf.to_object(_compose("lapal_sac", cmd[2:])), LapalSACConfig)


def test_the_benchmark_commands_are_found():
    pages = {page for page, _ in benchmark_harness_commands()}
    assert {"benchmarks/mujoco/walker2d_utd1_gp/README.md", "docs/robosuite.md"} <= pages
