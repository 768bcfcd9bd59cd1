"""Physics-engine plant for it2track: a MuJoCo differential-drive robot, in Python.

This process takes the place of the simulated robot plant in an it2track pipeline run, like
examples/python/plant_driver.py (whose ports, heartbeats, counting and watchdog it copies), but
a command moves a MuJoCo model of the robot instead of the kinematic model. It talks to the
other services over iceoryx2 0.10 shared memory, following docs/interfaces.md: it subscribes to
`it2track/tick`, `it2track/episode` and `it2track/disturbance/wheels`, and publishes the robot's
pose on `it2track/plant/pose` (and notifies the event service of the same name after each
sample).

The orchestrator starts it when a scenario names it as the plant's command (paths relative to
the working directory; configs/physics/*.toml are meant to be run from the repository root):

    [services.plant]
    command = [".venv/bin/python3", "examples/mujoco/plant_driver.py"]

and passes these environment variables:

    IT2TRACK_SERVICE     the service replaced: "plant"
    IT2TRACK_IOX_CONFIG  the run's iceoryx2 config file (loaded before creating the node)
    IT2TRACK_RUN_DIR     the run directory (mujoco.json is written there)
    IT2TRACK_CONFIG      the scenario file or embedded name (not read here)
    IT2TRACK_SCENARIO_JSON  the resolved scenario, every default applied (read here)
    IT2TRACK_ORCHESTRATOR_PID  the orchestrator: the driver exits when it is no longer its parent

With `external = true` instead, start it by hand with IT2TRACK_IOX_CONFIG and IT2TRACK_RUN_DIR
set: it then reads the resolved scenario from <run_dir>/scenario.json.

The robot (`[plant.mujoco]`, services/src/model/robot.rs `MujocoRobot`) comes resolved in the
scenario's "robot", its defaults applied:

    timestep = 0.002      physics step (s); each command is applied for period / timestep steps
    wheel_radius = 0.05   (m)
    chassis_mass = 2.0    (kg)
    payload_mass = 0.0    extra mass the chassis carries (kg)
    wheel_mass = 0.2      (kg, each wheel)
    friction = 1.0        sliding friction coefficient of the wheels on the floor
    actuator_gain = 5.0   velocity servo gain of each wheel (N m s / rad)
    force_limit = 2.0     largest torque each wheel's motor gives (N m)
    armature = 0.005      each wheel's motor rotor inertia, reflected to the wheel (kg m^2)

The MJCF model is built here from those, `plant.half_wheelbase` (L) and the scenario's
"robot_shape" (services/src/model/plant.rs `RobotShape`, which it2track's dynamic plant uses
too): a box chassis on a free joint (mass chassis_mass + payload_mass, 0.5 m x 0.16 m x 0.04 m
with the defaults, its centre 0.5 L behind the axle, at axle height); two cylinder wheels
(radius wheel_radius, 2 cm wide, mass wheel_mass) on hinges at L either side of the chassis
origin, each with the reflected motor rotor inertia (armature) and driven by a `<velocity>`
actuator (kv = actuator_gain, forcerange = +-force_limit) whose control is the commanded wheel
speed / wheel_radius (rad/s);
a frictionless caster sphere 2.8 L behind the axle on the floor, and a frictionless anti-tip
skid 1.8 L ahead of it, 3 mm clear of the floor; a floor plane with sliding friction
`friction`. Why:
- The armature: without it the wheel (2.5e-4 kg m^2) is so light that a velocity servo at its
  torque limit overshoots the target speed within one 2 ms step, every step (a chatter that
  throws the robot off the floor). The driver refuses a robot whose wheel inertia is below
  actuator_gain * timestep / 2 for that reason.
- The long tail: both motors' full reaction torque (2 force_limit = 4 N m) acts on the chassis;
  about the rear caster the robot's weight resists it with 5.6 N m (the caster 0.24 m behind
  the centre of mass, 2.4 kg), so it cannot lift the wheels off the floor (`tip_margin` in
  mujoco.json: 1.4 with the defaults). The skid stops a forward tip when braking.
- `integrator="implicitfast"` integrates the servos' damping implicitly (explicitly, kv *
  timestep / J = 1.9 is at the edge of stability, 2); `cone="elliptic"`: with pyramidal
  friction cones a slipping wheel's friction is not opposite its slip, which turned the robot
  under equal wheel commands in the first trials.

The pose is that of the chassis frame's origin, the midpoint of the wheel axle, which is the
point the kinematic model's (x, y) is; theta is the chassis yaw, unwrapped by accumulating its
change over every physics step. The paper's sign convention, omega = (v_L - v_R) / (2 L)
(positive heading rate when the LEFT wheel is faster), holds because the wheel driven by the
`left` command sits at y = -L in the chassis frame (the robot's right-hand side when looking
along its heading) and the `right` one at +L; kinematic_check.py checks that the MuJoCo robot
turns the same way and at the same rate as the kinematic model.

Reset: the model settles for 0.5 s at zero command once at start-up (to its resting height and
contact forces); at each episode's reset the settled state is placed at the scenario's
`initial_pose` (x, y and yaw set exactly, velocities zero), and tick 0 publishes exactly the
initial pose. Each tick k > 0 applies the command of tick k-1 (after `plant.max_wheel_speed`,
then `plant.wheel_scale`, as the Rust plant does) for period / timestep physics steps and
publishes the pose reached. A command that is missing, not finite or beyond
`limits.max_wheel_speed` is not applied; the last good one is held for `watchdog_ticks`
periods, then the wheels are commanded to stop (docs/interfaces.md, "Lost ticks and the plant's
watchdog"); `plant.integration` does not apply to a physics plant and is ignored.

At each episode's final tick (and when a reset or the end of the process cuts one short) it
writes <run_dir>/mujoco.json: the physics steps per tick, the robot, and per episode the ticks
driven, the ticks and physics steps in which a wheel's motor torque was at force_limit
(saturated), the peak commanded and applied wheel speeds, the peak motor torque, the peak
chassis pitch (rad) and the physics steps in which a wheel was off the floor. A driver
restarted within the same run keeps the episodes its predecessor wrote; one killed loses the
episode it was in.

It sends a heartbeat (`it2track/heartbeat`) every 100 ms and whenever its counts of refused
samples and skipped ticks change, so the orchestrator restarts it when it hangs.
It exits 0 on the shutdown tick, on SIGINT/SIGTERM or when its parent process is gone, and
exits 1 with a message on stderr on any error.

Requires `pip install iceoryx2==0.10.0 mujoco==4.1.0` and Python 3.11 or newer.
"""

import os

# The orchestrator's pid, if it started us; else our parent at start (read first, so a
# parent that dies during startup is noticed).
PARENT_PID = int(os.environ.get("IT2TRACK_ORCHESTRATOR_PID") or os.getppid())

import json
import math
import re
import signal
import sys

import iceoryx2 as iox
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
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
    take_reset,
)
import numpy as np

# MuJoCo is imported once the ports are up (`run`), so that a restarted plant connects
# sooner: importing iceoryx2 and mujoco takes 0.3 s each.
mujoco = None


def import_mujoco():
    global mujoco
    if mujoco is None:
        import mujoco as module

        mujoco = module


STATS_FILE = "mujoco.json"

SETTLE_S = 0.5  # at zero command, once, before the first reset
ROBOT_KEYS = {
    "timestep",
    "wheel_radius",
    "chassis_mass",
    "payload_mass",
    "wheel_mass",
    "friction",
    "actuator_gain",
    "force_limit",
    "armature",
}
SHAPE_KEYS = {
    "wheel_width",
    "chassis_centre",
    "chassis_size",
    "caster",
    "caster_radius",
    "skid",
    "skid_clearance",
}


def keys_of(table, keys, what, source):
    """`table` (a dict of numbers, or a list of them) when it has exactly `keys`."""
    if not isinstance(table, dict) or set(table) != keys:
        got = sorted(table) if isinstance(table, dict) else type(table).__name__
        raise DriverError(f"{source}: {what} must have {sorted(keys)} (got {got})")
    return table


def load_scenario():
    """Returns (initial_pose, period, plant, max_wheel_speed) from the resolved scenario
    (IT2TRACK_SCENARIO_JSON, or <IT2TRACK_RUN_DIR>/scenario.json); `plant` holds
    half_wheelbase, watchdog_ticks, max_wheel_speed (None: unlimited), wheel_scale, the robot
    (`robot`: [plant.mujoco] resolved) and its shape (`robot_shape`)."""
    scenario, source = resolved_scenario()
    try:
        pose = tuple(float(v) for v in scenario["initial_pose"])
        period = float(scenario["period"])
        table = dict(scenario["plant"])
        limit = table.pop("max_wheel_speed")
        plant = {
            "half_wheelbase": float(table.pop("half_wheelbase")),
            "watchdog_ticks": int(table.pop("watchdog_ticks")),
            "max_wheel_speed": None if limit is None else float(limit),
            "wheel_scale": tuple(float(v) for v in table.pop("wheel_scale")),
        }
        table.pop("integration")  # how the kinematic plant integrates; not a physics plant's
        table.pop("mujoco")  # resolved in scenario["robot"]
        model = table.pop("model")
        robot = keys_of(scenario["robot"], ROBOT_KEYS, "robot", source)
        plant["robot"] = {k: float(v) for k, v in robot.items()}
        plant["shape"] = keys_of(scenario["robot_shape"], SHAPE_KEYS, "robot_shape", source)
        max_wheel_speed = float(scenario["limits"]["max_wheel_speed"])
    except (KeyError, TypeError, ValueError) as e:
        raise DriverError(f"{source}: not a resolved it2track scenario ({type(e).__name__}: {e})")
    if len(pose) != 3 or len(plant["wheel_scale"]) != 2:
        raise DriverError(f"{source}: initial_pose needs 3 values and plant.wheel_scale 2")
    if model != "kinematic":
        raise DriverError(
            f"{source}: plant.model = {model!r} describes it2track's own plant; this driver "
            "is the plant here (leave plant.model out)"
        )
    # Refuse plant options this driver does not know rather than silently ignoring them.
    if table:
        raise DriverError(f"{source}: plant.{', '.join(sorted(table))} not supported by this driver")
    return pose, period, plant, max_wheel_speed


def robot_xml(robot, shape, half_wheelbase):
    """The MJCF model of the robot on its floor (see the module docstring)."""
    r, L = robot["wheel_radius"], half_wheelbase
    w = 0.5 * shape["wheel_width"]
    length, width, height = shape["chassis_size"]
    hx, hy, hz = 0.5 * length, 0.5 * width, 0.5 * height
    bx = shape["chassis_centre"]
    rc = shape["caster_radius"]
    m = robot["chassis_mass"] + robot["payload_mass"]
    ixx = m / 12.0 * ((2 * hy) ** 2 + (2 * hz) ** 2)
    iyy = m / 12.0 * ((2 * hx) ** 2 + (2 * hz) ** 2)
    izz = m / 12.0 * ((2 * hx) ** 2 + (2 * hy) ** 2)
    mu, kv, f = robot["friction"], robot["actuator_gain"], robot["force_limit"]

    def sphere(name, x, lift):
        # Frictionless (condim 1, and priority over the floor's friction).
        return (
            f'<geom name="{name}" type="sphere" pos="{x!r} 0 {-(r - rc) + lift!r}" '
            f'size="{rc!r}" condim="1" priority="1" friction="0 0 0"/>'
        )

    def wheel(name, y):
        return f"""<body name="{name}" pos="0 {y!r} 0">
        <joint name="{name}" type="hinge" axis="0 1 0" armature="{robot['armature']!r}"/>
        <geom name="{name}" type="cylinder" size="{r!r} {w!r}" zaxis="0 1 0"
              mass="{robot['wheel_mass']!r}" friction="{mu!r} 0 0"/>
      </body>"""

    def servo(name):
        return (
            f'<velocity name="{name}" joint="{name}" kv="{kv!r}" '
            f'forcelimited="true" forcerange="{-f!r} {f!r}"/>'
        )

    return f"""<mujoco model="it2track-differential-drive">
  <compiler angle="radian"/>
  <option timestep="{robot['timestep']!r}" integrator="implicitfast" cone="elliptic"
          gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" friction="{mu!r} 0 0"/>
    <body name="chassis" pos="0 0 {r!r}">
      <freejoint name="chassis"/>
      <inertial pos="{bx!r} 0 0" mass="{m!r}" diaginertia="{ixx!r} {iyy!r} {izz!r}"/>
      <geom name="chassis" type="box" pos="{bx!r} 0 0" size="{hx!r} {hy!r} {hz!r}"/>
      {sphere("caster", shape["caster"], 0.0)}
      {sphere("skid", shape["skid"], shape["skid_clearance"])}
      <!-- The paper's convention, omega = (v_L - v_R) / 2L: the left command's wheel at -L. -->
      {wheel("right", L)}
      {wheel("left", -L)}
    </body>
  </worldbody>
  <actuator>
    {servo("right")}
    {servo("left")}
  </actuator>
</mujoco>
"""


def yaw_of(q):
    """Yaw of a unit quaternion (w, x, y, z), in (-pi, pi]."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def check_robot(robot, period):
    """Refuses a robot this driver cannot simulate soundly; returns the physics steps per
    period."""
    steps = round(period / robot["timestep"])
    if steps < 1 or abs(steps * robot["timestep"] - period) > 1e-9 * period:
        raise DriverError(
            f"period {period} s is not a whole number of plant.mujoco.timestep "
            f"({robot['timestep']} s)"
        )
    # A velocity servo at its torque limit changes the wheel's speed by force_limit *
    # timestep / J in one step; beyond twice the band in which it is not saturated
    # (force_limit / actuator_gain either side) it overshoots every step and chatters.
    inertia = 0.5 * robot["wheel_mass"] * robot["wheel_radius"] ** 2 + robot["armature"]
    if inertia < 0.5 * robot["actuator_gain"] * robot["timestep"]:
        raise DriverError(
            f"plant.mujoco.actuator_gain {robot['actuator_gain']} with timestep "
            f"{robot['timestep']} s needs a wheel inertia of at least actuator_gain * "
            f"timestep / 2 = {0.5 * robot['actuator_gain'] * robot['timestep']:.4g} kg m^2 "
            f"(this robot's is {inertia:.4g}): the servo would chatter; lower either"
        )
    return steps


class MujocoPlant:
    """The robot in MuJoCo: `reset(pose)`, then `drive(right, left)` once per period."""

    def __init__(self, robot, shape, half_wheelbase, period):
        self.robot = robot
        self.steps_per_tick = check_robot(robot, period)
        import_mujoco()
        self.xml = robot_xml(robot, shape, half_wheelbase)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as e:
            raise DriverError(f"MuJoCo refused the robot model: {e}")
        self.data = mujoco.MjData(self.model)
        self.right = self.model.actuator("right").id
        self.left = self.model.actuator("left").id
        self.wheel_geoms = (self.model.geom("right").id, self.model.geom("left").id)
        if self.model.geom("floor").id != 0:
            raise DriverError("the floor must be the model's first geom")
        self.force_limit = robot["force_limit"]
        # How far the full reaction torque of both motors is from lifting the wheels off the
        # floor about the rear caster: (weight x lever) / (2 force_limit); above 1, it cannot.
        total = robot["chassis_mass"] + robot["payload_mass"] + 2.0 * robot["wheel_mass"]
        com_x = shape["chassis_centre"] * (total - 2.0 * robot["wheel_mass"]) / total
        lever = com_x - shape["caster"]
        self.tip_margin = total * 9.81 * lever / (2.0 * robot["force_limit"])
        # Settle once from wheel-and-caster contact at the nominal height.
        for _ in range(round(SETTLE_S / robot["timestep"])):
            mujoco.mj_step(self.model, self.data)
        self.settled = self.data.qpos.copy()
        self.theta = 0.0
        self.yaw = 0.0
        self.clear_peaks()

    def clear_peaks(self):
        self.peak_force = 0.0  # largest |motor torque|
        self.peak_pitch = 0.0  # largest |chassis pitch| (rad)
        self.wheel_off_steps = 0  # steps in which a wheel did not touch the floor

    def reset(self, pose):
        """The settled robot at `pose` (x, y, unwrapped theta), at rest."""
        x, y, theta = pose
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = self.settled
        # Settled roll and pitch (yaw of the settled state removed), then the pose's yaw.
        settled_q = self.settled[3:7].copy()
        unyaw = np.empty(4)
        half = -0.5 * yaw_of(settled_q)
        mujoco.mju_mulQuat(unyaw, np.array([math.cos(half), 0.0, 0.0, math.sin(half)]), settled_q)
        q = np.empty(4)
        mujoco.mju_mulQuat(
            q, np.array([math.cos(0.5 * theta), 0.0, 0.0, math.sin(0.5 * theta)]), unyaw
        )
        d.qpos[0], d.qpos[1] = x, y
        d.qpos[3:7] = q
        d.qvel[:] = 0.0
        d.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, d)
        self.theta, self.yaw = theta, yaw_of(d.qpos[3:7])

    def drive(self, right, left):
        """Drives the wheels at (right, left) m/s for one period; returns the pose reached and
        the number of physics steps in which a motor was at its torque limit."""
        m, d = self.model, self.data
        r = self.robot["wheel_radius"]
        d.ctrl[self.right] = right / r
        d.ctrl[self.left] = left / r
        at_limit = self.force_limit * (1.0 - 1e-9)
        saturated = 0
        qpos, force = d.qpos, d.actuator_force  # views into the MuJoCo data
        right_geom, left_geom = self.wheel_geoms
        for _ in range(self.steps_per_tick):
            mujoco.mj_step(m, d)
            w, qx, qy, qz = qpos[3:7].tolist()
            yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            turn = yaw - self.yaw
            self.theta += turn - 2.0 * math.pi * round(turn / (2.0 * math.pi))
            self.yaw = yaw
            pitch = abs(math.asin(max(-1.0, min(1.0, 2.0 * (w * qy - qz * qx)))))
            if pitch > self.peak_pitch:
                self.peak_pitch = pitch
            # The floor is geom 0, so a wheel touching it is a contact's second geom.
            touching = d.contact.geom2[: d.ncon].tolist()
            if right_geom not in touching or left_geom not in touching:
                self.wheel_off_steps += 1
            f = force.tolist()
            fr, fl = abs(f[self.right]), abs(f[self.left])
            if fr > self.peak_force or fl > self.peak_force:
                self.peak_force = max(fr, fl)
            if fr >= at_limit or fl >= at_limit:
                saturated += 1
        return (float(d.qpos[0]), float(d.qpos[1]), self.theta), saturated


def applied(right, left, plant):
    """The wheel speeds the plant applies: limited, then scaled (PlantConfig::applied)."""
    limit = plant["max_wheel_speed"]
    if limit is not None:
        right, left = min(max(right, -limit), limit), min(max(left, -limit), limit)
    return right * plant["wheel_scale"][0], left * plant["wheel_scale"][1]


class Stats:
    """Per-episode actuator figures, written to <run_dir>/mujoco.json."""

    def __init__(self, plant, robot):
        self.run_dir = os.environ.get("IT2TRACK_RUN_DIR")
        self.header = {
            "steps_per_tick": robot.steps_per_tick,
            "tip_margin": robot.tip_margin,
            "timestep": robot.robot["timestep"],
            "robot": robot.robot,
            "half_wheelbase": plant["half_wheelbase"],
            "max_wheel_speed": plant["max_wheel_speed"],
            "wheel_scale": list(plant["wheel_scale"]),
            "mujoco_version": mujoco.__version__,
            "run": run_tag(),
        }
        self.episodes = []
        # Episodes an earlier process of this run (before a restart) recorded.
        if self.run_dir:
            try:
                with open(os.path.join(self.run_dir, STATS_FILE)) as f:
                    old = json.load(f)
                if old.get("run") == self.header["run"]:
                    self.episodes = list(old.get("episodes", []))
            except (OSError, ValueError, AttributeError):
                pass
        self.current = None

    def start(self, episode, robot):
        self.finish(completed=False)
        robot.clear_peaks()
        self.current = {
            "episode": episode,
            "reached_final_tick": False,
            "ticks_driven": 0,
            "saturated_ticks": 0,
            "saturated_steps": 0,
            "peak_command_wheel_speed": 0.0,
            "peak_applied_wheel_speed": 0.0,
            "peak_motor_torque": 0.0,
            "peak_pitch": 0.0,
            "wheel_off_floor_steps": 0,
        }

    def tick(self, command, wheels, saturated, robot):
        c = self.current
        c["ticks_driven"] += 1
        c["saturated_steps"] += saturated
        c["saturated_ticks"] += saturated > 0
        c["peak_command_wheel_speed"] = max(c["peak_command_wheel_speed"], *map(abs, command))
        c["peak_applied_wheel_speed"] = max(c["peak_applied_wheel_speed"], *map(abs, wheels))
        c["peak_motor_torque"] = float(robot.peak_force)
        c["peak_pitch"] = robot.peak_pitch
        c["wheel_off_floor_steps"] = robot.wheel_off_steps

    def finish(self, completed):
        """Records the current episode (at its final tick, or ended otherwise: a reset or
        shutdown before its final tick, after a divergence or a failure) and writes."""
        if self.current is None:
            return
        self.current["reached_final_tick"] = completed
        self.episodes.append(self.current)
        self.current = None
        if not self.run_dir:
            return
        path = os.path.join(self.run_dir, STATS_FILE)
        with open(path + ".tmp", "w") as f:
            json.dump({**self.header, "episodes": self.episodes}, f, indent=2)
            f.write("\n")
        os.replace(path + ".tmp", path)


def run_tag():
    """The run's iceoryx2 prefix (`it2t<pid>_`), which tells this run's mujoco.json from an
    earlier run's in a reused run directory."""
    try:
        with open(os.environ.get("IT2TRACK_IOX_CONFIG", "")) as f:
            found = re.search(r'prefix\s*=\s*"([^"]*)"', f.read())
        return found.group(1) if found else None
    except OSError:
        return None


def run():
    service = os.environ.get("IT2TRACK_SERVICE", "plant")
    if service != "plant":
        raise DriverError(f"IT2TRACK_SERVICE={service!r}: this driver only replaces the plant")
    initial_pose, period, plant, max_wheel_speed = load_scenario()
    watchdog_ticks = plant["watchdog_ticks"]
    check_robot(plant["robot"], period)

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))

    # The model before the ports: the orchestrator starts the clock once the plant has
    # subscribed, and a lockstep tick 0 that waits for the model (importing mujoco and
    # settling take 0.5 s or more on a loaded machine) passes its deadline and runs on.
    robot = MujocoPlant(plant["robot"], plant["shape"], plant["half_wheelbase"], period)
    ports = PlantPorts()
    stats = Stats(plant, robot)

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
            stats.finish(completed=False)
            return 0
        ticks = receive_all(ports.ticks, Tick)
        commands.receive(receive_all(ports.wheels, WheelMsg))

        for tick in ticks:
            if tick.kind == TICK_SHUTDOWN:
                ports.heartbeat(episode, commands.rejected, commands.missing, leaving=True)
                stats.finish(completed=False)
                return 0
            if tick.kind == TICK_JOIN and episode is not None and episode >= tick.episode:
                # Another service's replacement joins; this plant is already in the episode.
                for msg in receive_all(ports.episodes, EpisodeReset):
                    resets[msg.episode] = msg
                resets = {e: r for e, r in resets.items() if e > tick.episode}
                continue
            if tick.kind in (TICK_RESET, TICK_JOIN):
                for msg in receive_all(ports.episodes, EpisodeReset):
                    resets[msg.episode] = msg
                take_reset(resets, tick.episode)
                resets = {e: r for e, r in resets.items() if e > tick.episode}
                # A join (never sent to a plant: a failed plant's episode runs again from tick
                # 0) enters at its tick from the initial pose, as the Rust plant node would.
                start = tick.tick if tick.kind == TICK_JOIN else 0
                episode, pose = tick.episode, initial_pose
                commands.start(episode, start)
                robot.reset(initial_pose)
                stats.start(episode, robot)
            elif tick.kind in (TICK_STEP, TICK_FINAL):
                if tick.episode != episode:
                    if episode is None or tick.episode < episode:
                        # Before the first reset (a restarted process sees the running
                        # episode's ticks), or a stale tick of an earlier episode.
                        continue
                    raise DriverError(
                        f"it2track/tick: expected episode {episode}, got episode "
                        f"{tick.episode} tick {tick.tick} before its reset"
                    )
                if tick.tick > 0:
                    command = commands.command(tick.tick)
                    wheels = applied(*command, plant)
                    pose, saturated = robot.drive(*wheels)
                    stats.tick(command, wheels, saturated, robot)
                ports.send_pose(episode, tick.tick, pose)
                if tick.kind == TICK_FINAL:
                    stats.finish(completed=True)
            else:
                raise DriverError(f"it2track/tick: unknown kind {tick.kind}")


def main():
    try:
        return run()
    except DriverError as e:
        print(f"plant_driver: {e}", file=sys.stderr)
    except Exception as e:  # iceoryx2 and MuJoCo errors (service creation, sending) and the like
        print(f"plant_driver: {type(e).__name__}: {e}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
