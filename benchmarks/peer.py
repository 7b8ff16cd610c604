"""Add MuJoCo Playground's Go1 joystick training speed (the peer, measured in the same job
by ../shared/bench/anchor_go1.py) to a throughput.json, as physics steps/s beside ours.

    python benchmarks/peer.py THROUGHPUT_JSON ANCHOR_JSON

The peer reports env steps/s after compilation; its physics steps per env step come from
its own config (ctrl_dt / sim_dt: 0.02 / 0.004 = 5 for Go1JoystickFlatTerrain), read
from mujoco_playground where it is installed. Writes `peer_playground_env_steps_per_s`,
`peer_playground_physics_steps_per_s`, `peer_num_envs` and `speedup_vs_peer` (our headline
training physics steps/s over the peer's; the issue's target is >= 1.5).
"""

from __future__ import annotations

import json
import pathlib
import sys
from typing import NoReturn


def peer_substeps(env_name: str) -> int:
    """Physics steps per control step of a Playground env, from its default config."""
    from mujoco_playground import registry

    config = registry.get_default_config(env_name)
    return round(config.ctrl_dt / config.sim_dt)


def with_peer(ours: dict, anchor: dict, substeps: int) -> dict:
    """`ours` with the peer's numbers and our speed-up over it."""
    ppo = anchor["ppo"]
    physics = ppo["sps_after_compile"] * substeps
    return ours | {
        "peer_playground_env": ppo["env"],
        "peer_num_envs": ppo["num_envs"],
        "peer_substeps": substeps,
        "peer_playground_env_steps_per_s": round(ppo["sps_after_compile"]),
        "peer_playground_physics_steps_per_s": round(physics),
        "speedup_vs_peer": round(ours["train_physics_steps_per_s"] / physics, 2),
    }


def load(path: pathlib.Path, key: str, why: str) -> dict:
    """The JSON object in `path`, which must hold `key`; else one line and exit 2."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")
    if not isinstance(data, dict) or key not in data:
        fail(f"{path}: no '{key}' entry ({why})")
    return data


def fail(message: str) -> NoReturn:
    print(f"peer.py: {message}", file=sys.stderr)
    sys.exit(2)


def main() -> None:
    if len(sys.argv) != 3:
        fail("usage: python benchmarks/peer.py THROUGHPUT_JSON ANCHOR_JSON")
    out, anchor_path = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
    ours = load(out, "train_physics_steps_per_s", "did throughput.py's headline row run?")
    anchor = load(anchor_path, "ppo", "did the peer's training run?")
    merged = with_peer(ours, anchor, peer_substeps(anchor["ppo"]["env"]))
    out.write_text(json.dumps(merged, indent=1) + "\n")
    print({k: v for k, v in merged.items() if k.startswith(("peer", "speedup"))})


if __name__ == "__main__":
    main()
