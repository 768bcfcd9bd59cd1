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

import signal
import sys

import iceoryx2 as iox
from it2track_plant import (
    TICK_SHUTDOWN,
    DriverError,
    EpisodeReset,
    Plant,
    PlantPorts,
    Tick,
    WheelMsg,
    receive_all,
    resolved_scenario,
)


def run():
    service = os.environ.get("IT2TRACK_SERVICE", "plant")
    if service != "plant":
        raise DriverError(f"IT2TRACK_SERVICE={service!r}: this driver only replaces the plant")
    plant = Plant(*resolved_scenario())

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))

    ports = PlantPorts()
    while True:
        ports.heartbeat(plant.episode, *plant.counts())
        try:
            ports.tick_listener.timed_wait(iox.Duration.from_millis(50))
        except iox.ListenerWaitError:
            pass  # interrupted by a signal; checked below
        if stop or os.getppid() != PARENT_PID:
            return 0
        ticks = receive_all(ports.ticks, Tick)
        # The resets after the ticks: each reset tick's reset came before it.
        plant.receive(receive_all(ports.episodes, EpisodeReset), receive_all(ports.wheels, WheelMsg))
        for tick in ticks:
            out = plant.tick(tick)
            if out == TICK_SHUTDOWN:
                ports.heartbeat(plant.episode, *plant.counts(), leaving=True)
                return 0
            if out is not None:
                ports.send_pose(*out)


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
