"""The plant's side of the it2track service interface (docs/interfaces.md) for Python drivers:
the payloads, the ports' QoS, the resolved scenario, the wheel commands' watchdog and counts,
and the constants every plant driver needs.
`plant_driver.py` (the kinematic model) and `../mujoco/plant_driver.py` (MuJoCo) use it.

Requires `pip install iceoryx2==0.10.0` and Python 3.11 or newer.
"""

import ctypes
import json
import math
import os
import time

import iceoryx2 as iox

TICK_STEP, TICK_FINAL, TICK_SHUTDOWN, TICK_RESET, TICK_JOIN = 0, 1, 2, 3, 4
PLANT_SERVICE_INDEX = 1  # docs/interfaces.md, it2track::Heartbeat
HEARTBEAT_INTERVAL_S = 0.1
NO_EPISODE = 2**64 - 1


# Payloads: repr(C), little-endian, alignment 8 (docs/interfaces.md, "Payloads").
class Tick(ctypes.Structure):
    _fields_ = [
        ("episode", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
        ("kind", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "it2track::Tick"


class EpisodeReset(ctypes.Structure):
    _fields_ = [
        ("episode", ctypes.c_uint64),
        ("scenario", ctypes.c_uint32),
        ("parameter_count", ctypes.c_uint32),
        ("parameters", ctypes.c_double * 24),
    ]

    @staticmethod
    def type_name():
        return "it2track::EpisodeReset"


class PoseMsg(ctypes.Structure):
    _fields_ = [
        ("episode", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
        ("x", ctypes.c_double),
        ("y", ctypes.c_double),
        ("theta", ctypes.c_double),
    ]

    @staticmethod
    def type_name():
        return "it2track::PoseMsg"


class WheelMsg(ctypes.Structure):
    _fields_ = [
        ("episode", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
        ("right", ctypes.c_double),
        ("left", ctypes.c_double),
    ]

    @staticmethod
    def type_name():
        return "it2track::WheelMsg"


class Heartbeat(ctypes.Structure):
    _fields_ = [
        ("service", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("episode", ctypes.c_uint64),
        ("count", ctypes.c_uint64),
        ("rejected", ctypes.c_uint64),
        ("missing", ctypes.c_uint64),
        ("leaving", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "it2track::Heartbeat"


class DriverError(Exception):
    pass


class Commands:
    """The wheel commands of the plant's episode, as docs/interfaces.md says: the command of
    tick k-1 is applied when tick k arrives; a missing or refused one is replaced by the last
    good one for `watchdog_ticks` periods, then by zero. Counted: skipped ticks `missing`;
    earlier episodes', repeated, late and unusable (not finite, beyond `max_wheel_speed`)
    commands `rejected`."""

    def __init__(self, watchdog_ticks, max_wheel_speed):
        self.watchdog_ticks = watchdog_ticks
        self.max_wheel_speed = max_wheel_speed
        self.inbox = []  # received WheelMsg samples not applied yet
        self.episode, self.next_wheel = None, 0
        self.last, self.missed = (0.0, 0.0), 0  # the last good command, periods since one came
        self.rejected, self.missing = 0, 0  # this episode's counts

    def receive(self, wheels):
        self.inbox.extend(wheels)

    def start(self, episode, tick):
        """Episode `episode` starts (or is entered) at `tick`."""
        self.episode, self.next_wheel = episode, tick
        self.last, self.missed = (0.0, 0.0), 0
        self.rejected, self.missing = 0, 0
        self.inbox = [w for w in self.inbox if w.episode >= episode]

    def _usable(self, right, left):
        return all(math.isfinite(v) and abs(v) <= self.max_wheel_speed for v in (right, left))

    def command(self, tick):
        """The (right, left) command to apply when tick `tick` (> 0) of the episode arrives."""
        episode, fresh = self.episode, None
        for wheel in self.inbox:
            if wheel.episode > episode:
                continue  # kept for its episode
            if wheel.episode < episode or wheel.tick < self.next_wheel:
                self.rejected += 1
                continue
            self.missing += wheel.tick - self.next_wheel
            self.next_wheel = wheel.tick + 1
            if wheel.tick + 1 == tick and self._usable(wheel.right, wheel.left):
                fresh = (wheel.right, wheel.left)
            else:
                self.rejected += 1
        self.inbox = [w for w in self.inbox if w.episode > episode]
        if fresh is not None:
            self.last, self.missed = fresh, 0
        else:
            self.missed += 1
        return self.last if self.missed <= self.watchdog_ticks else (0.0, 0.0)


def resolved_scenario():
    """The resolved scenario (IT2TRACK_SCENARIO_JSON, or <IT2TRACK_RUN_DIR>/scenario.json) as a
    dict, and where it came from."""
    text = os.environ.get("IT2TRACK_SCENARIO_JSON")
    source = "IT2TRACK_SCENARIO_JSON"
    if not text:
        source = os.path.join(os.environ.get("IT2TRACK_RUN_DIR", ""), "scenario.json")
        try:
            with open(source) as f:
                text = f.read()
        except OSError as e:
            raise DriverError(
                f"neither IT2TRACK_SCENARIO_JSON nor {source} gives the scenario ({e.strerror})"
            )
    try:
        return json.loads(text), source
    except json.JSONDecodeError as e:
        raise DriverError(f"{source}: not JSON ({e})")


def receive_all(subscriber, payload_type):
    """Drains a subscriber, returning copies of the payloads in arrival order."""
    out = []
    while True:
        sample = subscriber.receive()
        if sample is None:
            return out
        msg = payload_type()
        ctypes.memmove(ctypes.byref(msg), sample.payload_ptr, ctypes.sizeof(msg))
        sample.delete()
        out.append(msg)


def open_pubsub(node, name, payload_type):
    return (
        node.service_builder(iox.ServiceName.new(name))
        .publish_subscribe(payload_type)
        .subscriber_max_buffer_size(16)
        .history_size(0)
        .max_publishers(16 if name == "it2track/heartbeat" else 4)
        .max_subscribers(8)
        .max_nodes(16)
        .enable_safe_overflow(True)
        .open_or_create()
    )


def open_event(node, name):
    return (
        node.service_builder(iox.ServiceName.new(name))
        .event()
        .max_notifiers(8)
        .max_listeners(8)
        .max_nodes(16)
        .open_or_create()
    )


class PlantPorts:
    """The plant's node and ports on the run's iceoryx2 config (IT2TRACK_IOX_CONFIG), all
    opened at once: the orchestrator waits for every subscriber before tick 0."""

    def __init__(self):
        iox_config = os.environ.get("IT2TRACK_IOX_CONFIG")
        if not iox_config:
            raise DriverError("IT2TRACK_IOX_CONFIG is not set (the run's iceoryx2 config file)")
        iox.set_log_level_from_env_or(iox.LogLevel.Warn)
        node = (
            iox.NodeBuilder.new()
            .config(iox.config.from_file(iox.FilePath.new(iox_config)))
            .name(iox.NodeName.new("plant"))
            .signal_handling_mode(iox.SignalHandlingMode.Disabled)
            .create(iox.ServiceType.Ipc)
        )

        def subscriber(name, payload_type):
            return open_pubsub(node, name, payload_type).subscriber_builder().buffer_size(16).create()

        self.node = node
        self.ticks = subscriber("it2track/tick", Tick)
        self.tick_listener = open_event(node, "it2track/tick").listener_builder().create()
        self.episodes = subscriber("it2track/episode", EpisodeReset)
        self.wheels = subscriber("it2track/disturbance/wheels", WheelMsg)
        self.pose_pub = open_pubsub(node, "it2track/plant/pose", PoseMsg).publisher_builder().create()
        self.pose_notifier = open_event(node, "it2track/plant/pose").notifier_builder().create()
        self.heartbeat_pub = (
            open_pubsub(node, "it2track/heartbeat", Heartbeat).publisher_builder().create()
        )
        self.heartbeat_notifier = open_event(node, "it2track/heartbeat").notifier_builder().create()
        self.beat = Heartbeat(PLANT_SERVICE_INDEX, os.getpid(), NO_EPISODE, 0, 0, 0, 0, 0)
        self.last_beat = 0.0

    def send_pose(self, episode, tick, pose):
        self.pose_pub.send_copy(PoseMsg(episode, tick, *pose))
        self.pose_notifier.notify()

    def heartbeat(self, episode, rejected, missing, leaving=False):
        """Every HEARTBEAT_INTERVAL_S, at once when the counts change, and the last one
        (`leaving`) on the shutdown tick, once every command that came before it is counted."""
        beat = self.beat
        episode_id = NO_EPISODE if episode is None else episode
        changed = (beat.episode, beat.rejected, beat.missing) != (episode_id, rejected, missing)
        now = time.monotonic()
        if changed or leaving or now - self.last_beat >= HEARTBEAT_INTERVAL_S:
            beat.episode, beat.rejected, beat.missing = episode_id, rejected, missing
            beat.leaving = int(leaving)
            beat.count += 1
            self.heartbeat_pub.send_copy(beat)
            self.heartbeat_notifier.notify()
            self.last_beat = now
