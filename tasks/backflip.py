"""Backflip: one full backward turn about the pitch axis, landed on the feet.

Backward is nose-up: a negative angular velocity about the trunk's y (left) axis. The
paper's terms: reward the pitch rate, penalise rotation about the trunk's long axis and
joint torque; the termination penalty is phased in by the curriculum (curricula/flip.py).
Ours also penalises yaw (the heading stays) and adds a term for the landing
(`upright_after_turn`, see tasks/rotation.py).
"""

from mjx_skills.tasks.rotation import make_rotation_task

WEIGHTS = {
    "rotation_rate": 1.0,
    "off_axis_rate_l2": -0.05,
    "upright_after_turn": 2.0,
    "joint_torque_l2": -2e-4,
}
# R_bar: a full turn earns up to 2 pi ~ 6.3 of rotation reward (dt-scaled, paid until the
# turn is done), a flip with a third of its turn on the ground ~4.7, a tumble over the legs
# ~1.6 (rotation on the ground pays GROUND_SHARE, and a tumble earns no upright_after_turn);
# a flip landed upright adds up to 2 per second on its feet (weight 2: a third of the turn's
# worth, enough to pull the landing upright). 4.5 asks that most episodes nearly complete a
# flip before the penalty for a bad landing grows, and nothing short of a flip passes it
# (below); a step of 0.1 adds 1.0 of penalty at a time (max 10), small beside the flip's
# reward, so a policy that lands most flips keeps passing R_bar.
THRESHOLD = 4.5
STEP = 0.1
# Joint-target reach, rad per unit of action (the default is 0.5). The first full turn is
# an exploration event. CPU runs, 128 envs, lr 1e-3, seeds 0-3: at 0.5, seeds 0 and 3
# turned past 3 rad (iterations 170, 241); seeds 1 and 2 reared up to ~0.5 rad and never
# pushed off with the hind legs (no turn in 700-1700 iterations). At 0.8, seeds 0, 2 and 3
# turned (148, 221, 344), seeds 0 and 2 reached mu = 1 and landed 98 % at mu = 1; seed 1
# reached 3 rad by iteration 1242 (benchmarks/results/action_scale_cpu.json). On a GPU
# (H200, 2048 envs, R_bar overridden to 4.0, seed 0) 0.8 turned early but settled on a back
# walkover, which success rejects (benchmarks/results/skills.json).
ACTION_SCALE = 0.8
# Rotation with a foot or calf down pays a quarter (the shared default is a half). A back
# walkover (the full turn, under AIRBORNE_TURN of it in flight: no flip, no landing term)
# then earns at most pi + pi/4 ~ 3.9, below R_bar. At a half it earned up to pi + pi/2 ~ 4.7,
# above R_bar. Two of four 5-min GPU runs (128 envs) drifted to such turns once the
# penalty made sampled landings costly: the full turn kept, the part in flight fell from
# ~4 rad to 2.9 (H100: mu stuck at 0.9 at a return of ~4.3) or to 1.2 (H200: mu advanced
# to 1 on it), success to 0 (benchmarks/results/skills.json, backflip `previous`). At a
# quarter, CPU seeds 0 and 2 (128 envs) still turned and reached mu = 1, later (first 3 rad
# at iterations 231 and 770 against 148 and 221), and their best checkpoints landed 100 %
# and 94.8 % of 500 at mu = 1 (benchmarks/results/ground_share_cpu.json); on an H100 (128
# envs, seed 0) mu = 1 came at 2.96 min and 100 % of 1000 landed (skills.json).
GROUND_SHARE = 0.25

TASK = make_rotation_task(
    name="backflip",
    description="A standing backflip: one full backward turn, landed on the feet.",
    axis="pitch",
    direction=-1.0,
    weights=WEIGHTS,
    threshold=THRESHOLD,
    step=STEP,
    action_scale=ACTION_SCALE,
    ground_share=GROUND_SHARE,
)
