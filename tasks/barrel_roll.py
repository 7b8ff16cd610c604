"""Barrel roll: one full turn about the trunk's long (forward) axis, landed on the feet.

As the backflip about the roll axis (positive: the left side rises, the robot rolls to
its right), with the pitch and yaw rates penalised so no flip or turn is mixed in.
"""

from mjx_skills.tasks.rotation import make_rotation_task

WEIGHTS = {
    "rotation_rate": 1.0,
    "off_axis_rate_l2": -0.1,  # pitch and yaw: keeps the roll a roll, the heading kept
    "upright_after_turn": 2.0,
    "joint_torque_l2": -2e-4,
}
# R_bar and step: as the backflip (a rolled-over tumble stays below it; see tasks/backflip.py).
THRESHOLD = 4.5
STEP = 0.1

TASK = make_rotation_task(
    name="barrel_roll",
    description="A barrel roll: one full turn about the forward axis, landed on the feet.",
    axis="roll",
    direction=1.0,
    weights=WEIGHTS,
    threshold=THRESHOLD,
    step=STEP,
)
