"""A strict emulated ROS 2 robot on rmw_zenoh: a unicycle that takes velocity commands on
cmd_vel and publishes nav_msgs/Odometry on odom, speaking rmw_zenoh's wire as a real robot's
nodes do, behind a Zenoh router of its own (a router session in this process; the robot's
node is a peer session connected to it, as ROS nodes are to rmw_zenohd).

Strict as rmw_zenoh is: a command sample without a valid attachment of the robot's form, with
a CDR header that is not plain CDR, on a key of another type or hash, or whose payload does
not decode, is dropped and logged. Every command taken and every odom sample published is
logged as a JSON line (--log), and so is every liveliness token of its domain that it sees
come and go, for the test suite to check the plant against.

Needs PyPI eclipse-zenoh (1.4 to 1.10) and rosbags. Runs until SIGINT or SIGTERM, or for
--max-seconds at most. Prints "ready" once its tokens are declared and its first odom sample
is out.
"""

import argparse
import json
import math
import signal
import struct
import sys
import threading
import time

import numpy
import zenoh
from rosbags.typesys import Stores, get_typestore

TYPES = {
    "twist": ("geometry_msgs/msg/Twist", "geometry_msgs::msg::dds_::Twist_"),
    "twist-stamped": ("geometry_msgs/msg/TwistStamped",
                      "geometry_msgs::msg::dds_::TwistStamped_"),
    "odometry": ("nav_msgs/msg/Odometry", "nav_msgs::msg::dds_::Odometry_"),
}
QOS = "::,10:,:,:,,"
OLDER_NAMES = (b"sequence_number", b"source_timestamp", b"source_gid")

store = get_typestore(Stores.ROS2_JAZZY)


def rihs01(kind):
    return store.hash_rihs01(TYPES[kind][0])


def mangle(name):
    return name.replace("/", "%")


def attachment(form, sequence, gid):
    stamp = time.time_ns()
    if form == "current":
        return struct.pack("<qqB", sequence, stamp, 16) + gid
    out = b""
    for name, value in zip(OLDER_NAMES, (struct.pack("<q", sequence),
                                         struct.pack("<q", stamp), bytes([16]) + gid)):
        out += bytes([len(name)]) + name + value
    return out


def read_attachment(form, data):
    """(sequence, timestamp, gid) of an attachment of `form`, or None."""
    if data is None:
        return None
    if form == "current":
        if len(data) != 33 or data[16] != 16:
            return None
        sequence, stamp = struct.unpack_from("<qq", data)
        return sequence, stamp, data[17:].hex()
    values, at = [], 0
    for name, size in zip(OLDER_NAMES, (8, 8, 17)):
        if data[at:at + 1 + len(name)] != bytes([len(name)]) + name:
            return None
        at += 1 + len(name)
        values.append(data[at:at + size])
        at += size
    if at != len(data) or len(data) != 77 or values[2][0] != 16:
        return None
    return (struct.unpack("<q", values[0])[0], struct.unpack("<q", values[1])[0],
            values[2][1:].hex())


class Robot:
    def __init__(self, args):
        self.args = args
        self.lock = threading.Lock()
        self.log_file = open(args.log, "a", encoding="utf-8") if args.log else None
        x, y, yaw = (float(v) for v in args.start.split(","))
        self.pose = [x, y, yaw]
        self.velocity = (0.0, 0.0)
        self.odom_sequence = 0
        self.started = time.monotonic()
        self.gid = bytes(range(0x30, 0x40))
        ns = args.namespace.strip("/")
        self.prefix = f"/{ns}" if ns else ""
        self.cmd_topic = self.topic(args.cmd_vel)
        self.odom_topic = self.topic(args.odom)
        self.cmd_key = self.key(self.cmd_topic, args.cmd_type)
        self.odom_key = self.key(self.odom_topic, "odometry")

    def topic(self, name):
        return name if name.startswith("/") else f"{self.prefix}/{name}"

    def key(self, topic, kind):
        return f"{self.args.domain}/{topic.strip('/')}/{TYPES[kind][1]}/{rihs01(kind)}"

    def log(self, **event):
        if self.log_file:
            with self.lock:
                self.log_file.write(json.dumps(event) + "\n")
                self.log_file.flush()

    def drop(self, key, reason):
        self.log(event="dropped", key=key, reason=reason)

    def on_command(self, sample):
        key = str(sample.key_expr)
        if key != self.cmd_key:
            return self.drop(key, "key of another type or hash")
        raw = sample.attachment.to_bytes() if sample.attachment is not None else None
        found = read_attachment(self.args.attachment, raw)
        if found is None:
            return self.drop(key, "attachment")
        payload = bytes(sample.payload.to_bytes())
        if payload[:2] not in (b"\x00\x01", b"\x00\x00") or payload[2:4] != b"\x00\x00":
            return self.drop(key, "CDR header")
        try:
            message = store.deserialize_cdr(payload, TYPES[self.args.cmd_type][0])
        except Exception as e:  # any decoding failure is a dropped sample
            return self.drop(key, f"CDR: {e}")
        twist = message.twist if self.args.cmd_type == "twist-stamped" else message
        v, omega = twist.linear.x, twist.angular.z
        with self.lock:
            self.velocity = (v, omega)
        sequence, stamp, gid = found
        self.log(event="cmd", sequence=sequence, timestamp=stamp, gid=gid, v=v, omega=omega,
                 t=time.monotonic())

    def odometry(self, now_ns):
        t = store.types
        x, y, yaw = self.pose
        v, omega = self.velocity
        sec, nanosec = divmod(now_ns, 1_000_000_000)
        vector = t["geometry_msgs/msg/Vector3"]
        message = t["nav_msgs/msg/Odometry"](
            header=t["std_msgs/msg/Header"](
                stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                frame_id="odom"),
            child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](
                pose=t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                    orientation=t["geometry_msgs/msg/Quaternion"](
                        x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))),
                covariance=numpy.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](
                    linear=vector(x=v, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=omega)),
                covariance=numpy.zeros(36)),
        )
        return bytes(store.serialize_cdr(message, "nav_msgs/msg/Odometry"))

    def drive(self, session, stop):
        """The unicycle, integrated and published at the odom rate until `stop`."""
        period = 1.0 / self.args.odom_rate
        last = time.monotonic()
        while not stop.wait(period):
            now = time.monotonic()
            dt, last = now - last, now
            with self.lock:
                v, omega = self.velocity
                x, y, yaw = self.pose
                # Exact over the step: an arc of constant v and omega.
                if abs(omega) < 1e-12:
                    x, y = x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt
                else:
                    turned = yaw + omega * dt
                    x += v / omega * (math.sin(turned) - math.sin(yaw))
                    y -= v / omega * (math.cos(turned) - math.cos(yaw))
                    yaw = turned
                self.pose = [x, y, yaw]
            self.publish_odom(session)

    def publish_odom(self, session):
        silent = self.args.odom_for is not None and time.monotonic() - self.started > self.args.odom_for
        if self.args.no_odom or silent:
            return
        self.odom_sequence += 1
        with self.lock:
            x, y, yaw = self.pose
            payload = self.odometry(time.time_ns())
        extra = {}
        if self.args.odom_attachment != "none":
            extra["attachment"] = attachment(self.args.odom_attachment, self.odom_sequence,
                                             self.gid)
        session.put(self.odom_key, payload, **extra)
        self.log(event="odom", sequence=self.odom_sequence, x=x, y=y, yaw=yaw,
                 t=time.monotonic())

    def tokens(self, zid):
        ns = mangle(self.prefix or "/")
        base = f"@ros2_lv/{self.args.domain}/{zid}/0"
        node = "robot_base"
        cmd_hash = self.args.cmd_hash or rihs01(self.args.cmd_type)
        cmd_type = self.args.cmd_type_name or TYPES[self.args.cmd_type][1]
        out = [f"{base}/0/NN/%/{ns}/{node}"]
        if not self.args.no_subscription:
            out.append(f"{base}/10/MS/%/{ns}/{node}/{mangle(self.cmd_topic)}/"
                       f"{cmd_type}/{cmd_hash}/{QOS}")
        out.append(f"{base}/11/MP/%/{ns}/{node}/{mangle(self.odom_topic)}/"
                   f"{TYPES['odometry'][1]}/{rihs01('odometry')}/{QOS}")
        return out


def config(mode, listen=None, connect=None):
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        c.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        c.insert_json5("connect/endpoints", json.dumps(connect))
    return c


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--router", required=True, help="the router's endpoint, tcp/HOST:PORT")
    p.add_argument("--domain", type=int, default=0)
    p.add_argument("--namespace", default="")
    p.add_argument("--cmd-vel", default="cmd_vel")
    p.add_argument("--odom", default="odom")
    p.add_argument("--cmd-type", choices=["twist", "twist-stamped"], default="twist-stamped")
    p.add_argument("--cmd-type-name", help="the type its cmd_vel token names instead")
    p.add_argument("--cmd-hash", help="the type hash its cmd_vel token names instead")
    p.add_argument("--no-subscription", action="store_true", help="no cmd_vel token")
    p.add_argument("--attachment", choices=["current", "older"], default="current")
    p.add_argument("--odom-attachment", choices=["current", "older", "none"],
                   help="the form of its odom samples' attachments (default: --attachment)")
    p.add_argument("--no-odom", action="store_true")
    p.add_argument("--odom-for", type=float, help="publish odom for this many seconds only")
    p.add_argument("--odom-rate", type=float, default=100.0)
    p.add_argument("--start", default="0,0,0", help="x,y,yaw in its odom frame")
    p.add_argument("--log")
    p.add_argument("--max-seconds", type=float, default=600.0)
    args = p.parse_args()
    args.odom_attachment = args.odom_attachment or args.attachment
    robot = Robot(args)
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    router = zenoh.open(config("router", listen=[args.router]))
    node = zenoh.open(config("peer", listen=["tcp/127.0.0.1:0"], connect=[args.router]))
    subscriber = node.declare_subscriber(
        f"{args.domain}/{robot.cmd_topic.strip('/')}/**", robot.on_command)
    # What `ros2 node list` and `ros2 topic info -v` would read: every token of the domain.
    watch = node.liveliness().declare_subscriber(
        f"@ros2_lv/{args.domain}/**",
        lambda s: robot.log(event="token", key=str(s.key_expr), put=s.kind == zenoh.SampleKind.PUT),
        history=True)
    tokens = [node.liveliness().declare_token(k) for k in robot.tokens(str(node.zid()))]
    robot.publish_odom(node)
    driver = threading.Thread(target=robot.drive, args=(node, stop), daemon=True)
    driver.start()
    print("ready", flush=True)
    stop.wait(args.max_seconds)
    stop.set()
    driver.join()
    for t in tokens:
        t.undeclare()
    subscriber.undeclare()
    watch.undeclare()
    node.close()
    router.close()
    sys.exit(0)


main()
