"""Drives the MuJoCo robot of plant_driver.py open loop: a sequence of wheel commands, one per
period, from the scenario's initial pose, without a pipeline. `it2track open-loop` drives the
Rust plants (kinematic or dynamic) the same way and compares the paths.

    target/release/it2track config resolve configs/physics/star-mujoco.toml > /tmp/s.json
    .venv/bin/python3 examples/mujoco/replay.py --scenario /tmp/s.json \
        --commands commands.csv --out poses.csv

`--scenario` is a resolved scenario (`it2track config resolve`); its robot, shape, half
wheelbase and period are used. `--commands` is a CSV with the header `right,left`: row k
(from 0) is the wheel command (m/s, as applied: no limit or scale is applied here) driven over
period k. `--out` gets `tick,x,y,theta`: the initial pose at tick 0 and the pose after each
period (theta unwrapped), every value printed with repr (the shortest text that reads back
the same double).
"""

import argparse
import csv
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import plant_driver  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", required=True, help="a resolved scenario (JSON)")
    parser.add_argument("--commands", required=True, help="CSV: right,left per period")
    parser.add_argument("--out", required=True, help="CSV written: tick,x,y,theta")
    args = parser.parse_args()
    try:
        with open(args.scenario) as f:
            os.environ["IT2TRACK_SCENARIO_JSON"] = f.read()
        pose, period, plant, _ = plant_driver.load_scenario()
        with open(args.commands, newline="") as f:
            rows = list(csv.reader(f))
        if not rows or [c.strip() for c in rows[0]] != ["right", "left"]:
            raise ValueError(f"{args.commands}: the header must be right,left")
        commands = [(float(r), float(l)) for r, l in rows[1:]]
        robot = plant_driver.MujocoPlant(
            plant["robot"], plant["shape"], plant["half_wheelbase"], period
        )
    except (plant_driver.DriverError, ValueError, OSError) as e:
        print(f"replay: {e}", file=sys.stderr)
        return 2
    robot.reset(pose)
    with open(args.out, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["tick", "x", "y", "theta"])
        out.writerow([0, *map(repr, pose)])
        for k, (right, left) in enumerate(commands, start=1):
            pose, _ = robot.drive(right, left)
            out.writerow([k, *map(repr, pose)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
