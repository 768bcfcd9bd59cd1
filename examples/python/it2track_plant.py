"""The plant's side of the it2track service interface (docs/interfaces.md) for Python drivers:
the payloads, the resolved scenario, the wheel commands' watchdog and counts, the kinematic
plant's episodes (`Plant`), the constants every plant driver needs, and the ports on the run's
iceoryx2 shared memory (`PlantPorts`).
`plant_driver.py` (the kinematic model on iceoryx2), `../zenoh/plant_driver.py` (the same model
on another host, through Zenoh) and `../mujoco/plant_driver.py` (MuJoCo) use it.

The iceoryx2 ports need `pip install iceoryx2==0.10.0` (imported only by them); everything else
needs Python 3.11 or newer alone.
"""

import ctypes
import json
import math
import os
import time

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
        ("run", ctypes.c_uint64),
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


def take_reset(resets, episode):
    """Takes the EpisodeReset of `episode` from `resets` (episode -> reset); refuses a missing
    one and one that selects another scenario than the run's."""
    reset = resets.pop(episode, None)
    if reset is None:
        raise DriverError(f"it2track/episode: no EpisodeReset for episode {episode}")
    if reset.scenario != 0:
        raise DriverError(
            f"it2track/episode: episode {episode} selects scenario "
            f"{reset.scenario}; this driver only knows the run's scenario (0)"
        )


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


def plant_settings(scenario, source):
    """(initial_pose, period, half_wheelbase, watchdog_ticks, max_wheel_speed) of a resolved
    scenario (`source` names it in errors); plant options the kinematic model does not
    implement are refused rather than ignored."""
    try:
        pose = tuple(float(v) for v in scenario["initial_pose"])
        period = float(scenario["period"])
        plant = dict(scenario["plant"])
        half_wheelbase = float(plant.pop("half_wheelbase"))
        watchdog_ticks = int(plant.pop("watchdog_ticks"))
        max_wheel_speed = float(scenario["limits"]["max_wheel_speed"])
    except (KeyError, TypeError, ValueError) as e:
        raise DriverError(f"{source}: not a resolved it2track scenario ({type(e).__name__}: {e})")
    if plant.pop("model", "kinematic") != "kinematic":
        raise DriverError(f"{source}: plant.model: only \"kinematic\" is supported")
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


class Plant:
    """The kinematic plant's episodes, on any transport: it takes the episode resets, wheel
    commands and ticks that came, in that order, and says what to publish. Replace
    `integrate` (and the reset to the initial pose) with calls to a real robot to drive one."""

    def __init__(self, scenario, source):
        (self.initial_pose, self.period, self.half_wheelbase, watchdog_ticks,
         max_wheel_speed) = plant_settings(scenario, source)
        self.episode = None  # current episode, None before the first reset
        self.pose = self.initial_pose
        self.commands = Commands(watchdog_ticks, max_wheel_speed)
        self.resets = {}  # received EpisodeReset samples by episode

    def receive(self, resets, wheels):
        for msg in resets:
            self.resets[msg.episode] = msg
        self.commands.receive(wheels)

    def counts(self):
        return self.commands.rejected, self.commands.missing

    def tick(self, tick):
        """Acts on one tick: returns the (episode, tick, pose) to publish, None, or
        TICK_SHUTDOWN when the run is over."""
        if tick.kind == TICK_SHUTDOWN:
            return TICK_SHUTDOWN
        if tick.kind == TICK_RESET:
            take_reset(self.resets, tick.episode)
            self.episode, self.pose = tick.episode, self.initial_pose
            self.commands.start(self.episode, 0)
            return None
        if tick.kind == TICK_JOIN:
            # A restarted service enters the running episode; the plant is already in it
            # (it is not one that rejoins: docs/interfaces.md).
            if self.episode is None or tick.episode > self.episode:
                raise DriverError(f"it2track/tick: the plant cannot join running episode {tick.episode}")
            return None
        if tick.kind not in (TICK_STEP, TICK_FINAL):
            raise DriverError(f"it2track/tick: unknown kind {tick.kind}")
        if self.episode is None:
            return None  # a running episode's ticks before this process's first reset
        if tick.episode != self.episode:
            if tick.episode < self.episode:
                return None  # a stale tick of an earlier episode
            raise DriverError(
                f"it2track/tick: expected episode {self.episode}, got episode {tick.episode} "
                f"tick {tick.tick} before its reset"
            )
        if tick.tick > 0:
            right, left = self.commands.command(tick.tick)
            self.pose = integrate(self.pose, right, left, self.half_wheelbase, self.period)
        return (self.episode, tick.tick, self.pose)


class HeartbeatSender:
    """Heartbeats as docs/interfaces.md asks: every HEARTBEAT_INTERVAL_S, at once when the
    counts change, and the last one (`leaving`) on the shutdown tick, once every command that
    came before it is counted. `send` publishes one."""

    def __init__(self, send):
        self.send = send
        self.beat = Heartbeat(PLANT_SERVICE_INDEX, os.getpid(), NO_EPISODE, 0, 0, 0, 0, 0)
        self.last_beat = 0.0

    def __call__(self, episode, rejected, missing, leaving=False):
        beat = self.beat
        episode_id = NO_EPISODE if episode is None else episode
        changed = (beat.episode, beat.rejected, beat.missing) != (episode_id, rejected, missing)
        now = time.monotonic()
        if changed or leaving or now - self.last_beat >= HEARTBEAT_INTERVAL_S:
            beat.episode, beat.rejected, beat.missing = episode_id, rejected, missing
            beat.leaving = int(leaving)
            beat.count += 1
            self.send(beat)
            self.last_beat = now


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
    import iceoryx2 as iox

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
    import iceoryx2 as iox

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
        import iceoryx2 as iox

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
        self.heartbeat = HeartbeatSender(self._send_heartbeat)

    def _send_heartbeat(self, beat):
        self.heartbeat_pub.send_copy(beat)
        self.heartbeat_notifier.notify()

    def send_pose(self, episode, tick, pose):
        self.pose_pub.send_copy(PoseMsg(episode, tick, *pose))
        self.pose_notifier.notify()
