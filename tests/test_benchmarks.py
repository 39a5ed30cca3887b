"""Smoke tests of benchmark scripts that need no long run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_door_experts_report(tmp_path):
    for name, kwargs, returns in (
        ("jv", "{}", [10.0, 50.0, 40.0]),
        ("jp", '{"arm_controller": "JOINT_POSITION"}', [12.0, 80.0, 160.0]),
    ):
        run = tmp_path / name
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"env": "Door-Panda-v0", "env_kwargs": kwargs}))
        rows = ["env_frames,return_mean,return_std,success_rate"]
        rows += [f"{20000 * (i + 1)},{r},1.0,{0.2 * i:.1f}" for i, r in enumerate(returns)]
        (run / "eval.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "door_experts.py"), "--out", str(out)]
    cmd += ["--runs", str(tmp_path / "jv"), str(tmp_path / "jp")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    table = (out / "table.md").read_text().splitlines()
    assert table[2] == "| Door-Panda-v0 (JOINT_VELOCITY) | 60000 | 40.0 | 50.0 | 0.40 |"
    assert table[3] == "| Door-Panda-v0 (JOINT_POSITION) | 60000 | 160.0 | 160.0 | 0.40 |"
    assert len((out / "results.csv").read_text().splitlines()) == 7
    assert (out / "curves.png").stat().st_size > 5000
