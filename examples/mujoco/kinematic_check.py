"""Checks the MuJoCo robot of plant_driver.py against the kinematic model, without a pipeline.

Three constant commands (m/s), each held for `--seconds` (default 5) from rest at the origin:

    straight  right 0.2,  left 0.2   kinematic v = 0.2,  omega = 0
    turn      right 0.1,  left 0.2   kinematic v = 0.15, omega = +0.5 rad/s (left faster: positive)
    spin      right -0.1, left 0.1   kinematic v = 0,    omega = +1 rad/s

with the kinematic model of services/src/model/plant.rs: v = (v_R + v_L) / 2 and
omega = (v_L - v_R) / (2 L), L = 0.1 m (the paper's half wheelbase). The robot is driven through
`MujocoPlant.drive`, one 0.1 s period at a time as the driver does, and measured after the first
second (the start-up transient): v is the path length of the chassis origin over the time,
omega the change of the unwrapped heading over the time (the spin turns 5 rad, so it also
exercises the unwrapping).

The relative error of each quantity is |measured - kinematic| / |kinematic|, and for a quantity
whose kinematic value is 0 (the straight line's omega, the spin's v) the error over the scale the
command sets: max(|v_R|, |v_L|) for v, max(|v_R|, |v_L|) / L for omega. Tolerance: 5%: past
the start (where the motors saturate for a few steps), at these low speeds the motors are not
at their limit and the wheels roll, so the dynamic robot must move as the kinematic model
says; what is left is the contact's give (v 0.2% slow) and the wheels' 2 cm width, whose two
rim contacts scrub in a turn (omega up to 3% slow). It prints one JSON object (the saturated
physics steps in the transient and after it too) and exits 1 when an error is beyond the
tolerance.

    target/release/it2track config resolve paper/star > /tmp/star.json
    .venv/bin/python3 examples/mujoco/kinematic_check.py --scenario /tmp/star.json
        [--seconds 5] [--tolerance 0.05] [--robot '{"payload_mass": 1.0}']

`--scenario` is a resolved scenario (`it2track config resolve`, the JSON a driver gets): its
robot, robot shape and half wheelbase are used (HALF_WHEELBASE must be 0.1 m, the paper's);
`--robot` overrides entries of its robot ([plant.mujoco], see plant_driver.py).
"""

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import plant_driver  # noqa: E402

HALF_WHEELBASE = 0.1
PERIOD = 0.1
TRANSIENT_S = 1.0
CASES = {"straight": (0.2, 0.2), "turn": (0.1, 0.2), "spin": (-0.1, 0.1)}


def measure(plant, right, left, seconds):
    """(v, omega, saturated steps in the transient, saturated steps after it) of the robot
    under a constant command."""
    plant.reset((0.0, 0.0, 0.0))
    skip = round(TRANSIENT_S / PERIOD)
    ticks = round(seconds / PERIOD)
    if ticks <= skip:
        raise SystemExit(f"--seconds must be more than the {TRANSIENT_S} s transient")
    pose, saturated = (0.0, 0.0, 0.0), [0, 0]
    path, start = 0.0, None
    for k in range(1, ticks + 1):
        before = pose
        pose, s = plant.drive(right, left)
        saturated[k > skip] += s
        if k == skip:
            start = pose
        elif k > skip:
            path += math.hypot(pose[0] - before[0], pose[1] - before[1])
    span = (ticks - skip) * PERIOD
    return path / span, (pose[2] - start[2]) / span, *saturated


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--tolerance", type=float, default=0.05)
    parser.add_argument("--scenario", required=True, help="a resolved scenario (JSON)")
    parser.add_argument("--robot", default="{}", help="JSON object overriding robot entries")
    args = parser.parse_args()
    try:
        with open(args.scenario) as f:
            os.environ["IT2TRACK_SCENARIO_JSON"] = f.read()
        _, _, resolved, _ = plant_driver.load_scenario()
        if resolved["half_wheelbase"] != HALF_WHEELBASE:
            raise ValueError(f"the scenario's half wheelbase must be {HALF_WHEELBASE} m")
        robot = {**resolved["robot"], **{k: float(v) for k, v in json.loads(args.robot).items()}}
        unknown = sorted(set(robot) - plant_driver.ROBOT_KEYS)
        if unknown:
            raise ValueError(f"--robot: unknown entries {unknown}")
        plant = plant_driver.MujocoPlant(robot, resolved["shape"], HALF_WHEELBASE, PERIOD)
    except (plant_driver.DriverError, ValueError, OSError) as e:
        print(f"kinematic_check: {e}", file=sys.stderr)
        return 2

    out = {
        "tolerance": args.tolerance,
        "seconds": args.seconds,
        "transient_s": TRANSIENT_S,
        "half_wheelbase": HALF_WHEELBASE,
        "steps_per_tick": plant.steps_per_tick,
        "robot": robot,
        "cases": {},
    }
    worst = 0.0
    for name, (right, left) in CASES.items():
        v, omega, saturated_start, saturated = measure(plant, right, left, args.seconds)
        kin_v = 0.5 * (left + right)
        kin_omega = (left - right) / (2.0 * HALF_WHEELBASE)
        scale = max(abs(right), abs(left))
        err_v = abs(v - kin_v) / (abs(kin_v) or scale)
        err_omega = abs(omega - kin_omega) / (abs(kin_omega) or scale / HALF_WHEELBASE)
        worst = max(worst, err_v, err_omega)
        out["cases"][name] = {
            "right": right,
            "left": left,
            "v": v,
            "kinematic_v": kin_v,
            "v_rel_error": err_v,
            "omega": omega,
            "kinematic_omega": kin_omega,
            "omega_rel_error": err_omega,
            "saturated_steps_transient": saturated_start,
            "saturated_steps_measured": saturated,
        }
    out["worst_rel_error"] = worst
    out["passed"] = worst <= args.tolerance
    print(json.dumps(out, indent=2))
    return 0 if out["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
