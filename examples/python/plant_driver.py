"""Stand-in hardware driver for the it2track plant, in Python.

This process takes the place of the simulated robot plant in an it2track pipeline run. It talks
to the other services over iceoryx2 0.10 shared memory, following docs/interfaces.md: it
subscribes to `it2track/tick`, `it2track/episode` and `it2track/disturbance/wheels`, and
publishes the robot's pose on `it2track/plant/pose` (and notifies the event service of the same
name after each sample). The "hardware" here is the same differential-drive model as the Rust
plant (Euler step along the new heading, same float operations in the same order), so a run
with this driver should match a simulated run bit for bit. Replace `integrate` (and the reset to
the initial pose) with calls to a real robot to drive one.

The orchestrator starts it when a scenario names it as the plant's command:

    [services.plant]
    command = ["python3", "examples/python/plant_driver.py"]

and passes these environment variables:

    IT2TRACK_SERVICE     the service replaced: "plant"
    IT2TRACK_IOX_CONFIG  the run's iceoryx2 config file (loaded before creating the node)
    IT2TRACK_RUN_DIR     the run directory
    IT2TRACK_CONFIG      the scenario file or embedded name (not read here)
    IT2TRACK_SCENARIO_JSON  the resolved scenario, every default applied (read here)
    IT2TRACK_ORCHESTRATOR_PID  the orchestrator: the driver exits when it is no longer its parent

With `external = true` instead, start it by hand with IT2TRACK_IOX_CONFIG and IT2TRACK_RUN_DIR
set: it then reads the resolved scenario from <run_dir>/scenario.json.

From the scenario it uses `initial_pose`, `period`, `plant.half_wheelbase`,
`plant.watchdog_ticks` and `limits.max_wheel_speed`: a command that is missing, not finite or beyond
the limit is not applied; the last good one is held for `watchdog_ticks` periods, then the wheels
stop (docs/interfaces.md, "Lost ticks and the plant's watchdog").
It sends a heartbeat (`it2track/heartbeat`) every 100 ms and whenever its counts of refused
samples and skipped ticks change, so the orchestrator restarts it when it hangs.
It exits 0 on the shutdown tick, on SIGINT/SIGTERM or when its parent process is gone, and
exits 1 with a message on stderr on any error.

Requires `pip install iceoryx2==0.10.0` and Python 3.11 or newer.
"""

import os

# The orchestrator's pid, if it started us; else our parent at start (read first, so a
# parent that dies during startup is noticed).
PARENT_PID = int(os.environ.get("IT2TRACK_ORCHESTRATOR_PID") or os.getppid())

import math
import signal
import sys

import iceoryx2 as iox
from it2track_plant import (
    Commands,
    TICK_FINAL,
    TICK_JOIN,
    TICK_RESET,
    TICK_SHUTDOWN,
    TICK_STEP,
    DriverError,
    EpisodeReset,
    PlantPorts,
    Tick,
    WheelMsg,
    receive_all,
    resolved_scenario,
)


def load_scenario():
    """Returns (initial_pose, period, half_wheelbase, watchdog_ticks, max_wheel_speed) from the
    resolved scenario: IT2TRACK_SCENARIO_JSON, or <IT2TRACK_RUN_DIR>/scenario.json."""
    scenario, source = resolved_scenario()
    try:
        pose = tuple(float(v) for v in scenario["initial_pose"])
        period = float(scenario["period"])
        plant = dict(scenario["plant"])
        half_wheelbase = float(plant.pop("half_wheelbase"))
        watchdog_ticks = int(plant.pop("watchdog_ticks"))
        max_wheel_speed = float(scenario["limits"]["max_wheel_speed"])
    except (KeyError, TypeError, ValueError) as e:
        raise DriverError(f"{source}: not a resolved it2track scenario ({type(e).__name__}: {e})")

    # Refuse plant options this driver does not implement rather than silently ignoring them.
    if plant.pop("integration") != "euler-new-heading":
        raise DriverError(f"{source}: plant.integration: only \"euler-new-heading\" is supported")
    if [float(v) for v in plant.pop("wheel_scale")] != [1.0, 1.0]:
        raise DriverError(f"{source}: plant.wheel_scale other than [1, 1] is not supported")
    if plant.pop("max_wheel_speed") is not None:
        raise DriverError(f"{source}: plant.max_wheel_speed (actuator saturation) is not supported")
    plant.pop("mujoco", None)  # the physical robot of a physics-engine plant
    if plant:
        raise DriverError(f"{source}: plant.{', '.join(sorted(plant))} not supported by this driver")
    return pose, period, half_wheelbase, watchdog_ticks, max_wheel_speed


def integrate(pose, right, left, half_wheelbase, period):
    """One step of the Rust plant's model; keep the operation order for identical results."""
    x, y, theta = pose
    v = 0.5 * (left + right)
    omega = (left - right) / (2.0 * half_wheelbase)
    theta = theta + omega * period
    x = x + v * math.cos(theta) * period
    y = y + v * math.sin(theta) * period
    return (x, y, theta)


def run():
    service = os.environ.get("IT2TRACK_SERVICE", "plant")
    if service != "plant":
        raise DriverError(f"IT2TRACK_SERVICE={service!r}: this driver only replaces the plant")
    initial_pose, period, half_wheelbase, watchdog_ticks, max_wheel_speed = load_scenario()

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))

    ports = PlantPorts()

    episode = None  # current episode, None before the first reset
    pose = initial_pose
    commands = Commands(watchdog_ticks, max_wheel_speed)
    resets = {}  # received EpisodeReset samples by episode

    while True:
        ports.heartbeat(episode, commands.rejected, commands.missing)
        try:
            ports.tick_listener.timed_wait(iox.Duration.from_millis(50))
        except iox.ListenerWaitError:
            pass  # interrupted by a signal; checked below
        if stop or os.getppid() != PARENT_PID:
            return 0
        ticks = receive_all(ports.ticks, Tick)
        commands.receive(receive_all(ports.wheels, WheelMsg))

        for tick in ticks:
            if tick.kind == TICK_SHUTDOWN:
                ports.heartbeat(episode, commands.rejected, commands.missing, leaving=True)
                return 0
            if tick.kind == TICK_RESET:
                for msg in receive_all(ports.episodes, EpisodeReset):
                    resets[msg.episode] = msg
                reset = resets.pop(tick.episode, None)
                if reset is None:
                    raise DriverError(f"it2track/episode: no EpisodeReset for episode {tick.episode}")
                if reset.scenario != 0:
                    raise DriverError(
                        f"it2track/episode: episode {tick.episode} selects scenario "
                        f"{reset.scenario}; this driver only knows the run's scenario (0)"
                    )
                episode, pose = tick.episode, initial_pose
                commands.start(episode, 0)
            elif tick.kind == TICK_JOIN:
                # A restarted service enters the running episode; the plant is already in it
                # (it is not one that rejoins: docs/interfaces.md).
                if episode is None or tick.episode > episode:
                    raise DriverError(f"it2track/tick: the plant cannot join running episode {tick.episode}")
            elif tick.kind in (TICK_STEP, TICK_FINAL):
                if episode is None:
                    continue  # a running episode's ticks before this process's first reset
                if tick.episode != episode:
                    if tick.episode < episode:
                        continue  # a stale tick of an earlier episode
                    raise DriverError(
                        f"it2track/tick: expected episode {episode}, got episode {tick.episode} "
                        f"tick {tick.tick} before its reset"
                    )
                if tick.tick > 0:
                    right, left = commands.command(tick.tick)
                    pose = integrate(pose, right, left, half_wheelbase, period)
                ports.send_pose(episode, tick.tick, pose)
            else:
                raise DriverError(f"it2track/tick: unknown kind {tick.kind}")


def main():
    try:
        return run()
    except DriverError as e:
        print(f"plant_driver: {e}", file=sys.stderr)
    except Exception as e:  # iceoryx2 errors (service creation, sending) and the like
        print(f"plant_driver: {type(e).__name__}: {e}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
