"""benchmarks/peer.py: the peer's physics steps/s and our speed-up over it, and one line
with exit code 2 for a missing or incomplete input (no JAX here: cheap)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from bench_scripts import BENCHMARKS, benchmark_script

peer = benchmark_script("peer")
SCRIPT = BENCHMARKS / "peer.py"

ANCHOR = {"ppo": {"env": "Go1JoystickFlatTerrain", "num_envs": 8192, "sps_after_compile": 3e5}}


def test_the_peer_counts_its_own_substeps_and_we_divide_by_them():
    merged = peer.with_peer({"train_physics_steps_per_s": 3_000_000}, ANCHOR, substeps=5)
    assert merged["peer_playground_physics_steps_per_s"] == 1_500_000  # 3e5 env steps x 5
    assert merged["peer_playground_env_steps_per_s"] == 300_000
    assert merged["speedup_vs_peer"] == pytest.approx(2.0)
    assert merged["train_physics_steps_per_s"] == 3_000_000  # ours kept


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def test_bad_inputs_get_one_line_and_exit_2(tmp_path):
    ours = tmp_path / "throughput.json"
    ours.write_text(json.dumps({"train_physics_steps_per_s": 1}))
    anchor = tmp_path / "anchor.json"
    anchor.write_text(json.dumps({"raw": {}}))  # the peer's training never ran
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text("{")
    for args in [
        (),
        (str(ours), str(tmp_path / "missing.json")),
        (str(ours), str(anchor)),
        (str(corrupt), str(anchor)),
    ]:
        r = run(*args)
        assert r.returncode == 2, args
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert "no 'ppo' entry" in run(str(ours), str(anchor)).stderr
