"""Stand-in hardware driver for the it2track plant on another host, in Python, through Zenoh.

The run marks its plant `remote = true`; its bridge waits for this driver on Zenoh keys
(docs/interfaces.md, "On another host"; docs/remote.md). The plant's logic is the one of
`../python/it2track_plant.py` (the kinematic model, its watchdog and counts), so a run with
this driver matches a run with the local plant bit for bit. Replace `integrate` there (and the
reset to the initial pose) with calls to a real robot to drive one.

    python3 examples/zenoh/plant_driver.py --connect tcp/RUN-HOST:7447 [--namespace NS]

It waits for a run that waits for a plant, takes that run's resolved scenario from the run's
offer, asks to join, and once admitted serves the run. It leaves a run whose bridge's token
goes (the run was killed, or its bridge restarted after a fault) and waits for the next run, or
the same run again. It exits 0 on the run's shutdown tick or on SIGINT/SIGTERM, and 1 with a
message when the run refuses it (another plant serves it) or on any error.

Requires `pip install eclipse-zenoh==1.10.2` and Python 3.11 or newer.
"""

import argparse
import ctypes
import json
import os
import signal
import sys
import threading

import zenoh

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
from it2track_plant import (  # noqa: E402
    TICK_SHUTDOWN,
    DriverError,
    EpisodeReset,
    HeartbeatSender,
    Plant,
    PoseMsg,
    Tick,
    WheelMsg,
)

SERVICE = "plant"
QUERY_TIMEOUT_S = 5.0
# The service's inputs and outputs, as key chunks (the topic's name without `it2track/`).
INPUTS = {"tick": Tick, "episode": EpisodeReset, "disturbance/wheels": WheelMsg}


def open_session(args):
    """A session set as every it2track process sets its own: peer mode, no multicast scouting,
    explicit endpoints, the run's namespace and lease."""
    config = zenoh.Config()
    for key, value in [
        ("mode", "peer"),
        ("scouting/multicast/enabled", False),
        ("listen/endpoints", args.listen),
        ("connect/endpoints", args.connect),
        ("namespace", args.namespace),
        ("transport/link/tx/lease", args.lease_ms),
    ]:
        config.insert_json5(key, json.dumps(value))
    return zenoh.open(config)


def decode(payload_type, sample):
    data = sample.payload.to_bytes()
    if len(data) != ctypes.sizeof(payload_type):
        raise DriverError(f"{sample.key_expr}: a payload of {len(data)} bytes, not {ctypes.sizeof(payload_type)}")
    return payload_type.from_buffer_copy(data)


def ask(session, key, payload=None):
    """The first reply to a query of `key`, as JSON; None without one."""
    for reply in session.get(key, payload=payload, timeout=QUERY_TIMEOUT_S):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    return None


class Waiter:
    """Whatever the callbacks hand over, and a condition to sleep on until something comes."""

    def __init__(self):
        self.changed = threading.Condition()
        self.items = []

    def put(self, item):
        with self.changed:
            self.items.append(item)
            self.changed.notify()

    def take(self, timeout):
        with self.changed:
            if not self.items:
                self.changed.wait(timeout)
            items, self.items = self.items, []
            return items


def await_run(session, stop):
    """The offer of a run that waits for a plant: its bridge's token is alive."""
    tokens = Waiter()
    alive = []
    sub = session.liveliness().declare_subscriber(
        f"it2track/run/*/{SERVICE}/bridge",
        lambda s: tokens.put((str(s.key_expr).split("/")[2], s.kind == zenoh.SampleKind.PUT)),
        history=True,
    )
    try:
        while not stop:
            for run, up in tokens.take(0.1):
                alive = [r for r in alive if r != run] + ([run] if up else [])
            if alive:
                offer = ask(session, f"it2track/run/{alive[0]}/{SERVICE}/scenario")
                if offer is not None:
                    return offer
                alive.pop(0)  # gone meanwhile
        return None
    finally:
        sub.undeclare()


def serve(session, offer, stop):
    """Joins the run of `offer` and serves it; returns "finished", "gone" or "stopped"."""
    run = offer["run"]
    prefix = f"it2track/run/{run}/{SERVICE}"
    remote = str(session.info.zid())
    plant = Plant(offer["scenario"], f"run {run}'s offer")
    arrivals = Waiter()
    bridge_gone = threading.Event()
    watch = session.liveliness().declare_subscriber(
        f"{prefix}/bridge",
        lambda s: bridge_gone.set() if s.kind == zenoh.SampleKind.DELETE else None,
        history=True,
    )
    request = {"remote": remote, "pid": os.getpid(), "scenario": offer["scenario"]}
    reply = ask(session, f"{prefix}/join", json.dumps(request).encode())
    if reply is None:
        watch.undeclare()
        return "gone"
    if not reply["admitted"]:
        raise DriverError(f"run {run} refused this driver: {reply.get('reason')}")
    # Inputs first, then outputs, then the token: once the bridge sees it, nothing is lost.
    # One subscriber for every input: its callbacks come one at a time, in arrival order
    # (each subscriber's Python callbacks run on a thread of its own).
    def arrived(sample):
        chunk = str(sample.key_expr)[len(f"{prefix}/in/"):]
        if chunk in INPUTS:
            arrivals.put(decode(INPUTS[chunk], sample))

    subs = [session.declare_subscriber(f"{prefix}/in/**", arrived)]
    pose_pub = session.declare_publisher(f"{prefix}/out/{remote}/plant/pose")
    beat_pub = session.declare_publisher(f"{prefix}/out/{remote}/heartbeat")
    token = session.liveliness().declare_token(f"{prefix}/remote/{remote}")
    heartbeat = HeartbeatSender(lambda beat: beat_pub.put(bytes(beat)))
    print(f"plant_driver: serving run {run} (fingerprint {offer['fingerprint'][:8]})", file=sys.stderr)
    try:
        while True:
            heartbeat(plant.episode, *plant.counts())
            came = arrivals.take(0.05)
            if stop:
                return "stopped"
            if bridge_gone.is_set():
                return "gone"
            # In arrival order, across keys: the bridge sends a tick after what came before
            # it (its reset, the command it applies), and a command after the tick it answers.
            for msg in came:
                if isinstance(msg, EpisodeReset):
                    if msg.run != int(run, 16):
                        raise DriverError(f"an episode reset of run {msg.run:016x} on run {run}'s keys")
                    plant.receive([msg], [])
                    continue
                if isinstance(msg, WheelMsg):
                    plant.receive([], [msg])
                    continue
                out = plant.tick(msg)
                if out == TICK_SHUTDOWN:
                    heartbeat(plant.episode, *plant.counts(), leaving=True)
                    return "finished"
                if out is not None:
                    pose_pub.put(bytes(PoseMsg(out[0], out[1], *out[2])))
    finally:
        for declared in subs + [pose_pub, beat_pub, token, watch]:
            declared.undeclare()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", action="append", default=[], help="tcp/HOST:PORT of the run's bridge")
    parser.add_argument("--listen", action="append", default=[], help="tcp/HOST:PORT to listen on")
    parser.add_argument("--namespace", default="it2track", help="the run's [zenoh] namespace")
    parser.add_argument("--lease-ms", type=int, default=1000, help="the run's [zenoh] lease_ms")
    args = parser.parse_args()
    if not args.connect and not args.listen:
        parser.error("give --connect or --listen")
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    session = None
    try:
        session = open_session(args)
        print(f"plant_driver: waiting for a run (namespace {args.namespace})", file=sys.stderr)
        while True:
            offer = await_run(session, stop)
            if offer is None:
                return 0
            if serve(session, offer, stop) != "gone":
                return 0
            print(f"plant_driver: run {offer['run']} is gone; waiting for the next run", file=sys.stderr)
    except DriverError as e:
        print(f"plant_driver: {e}", file=sys.stderr)
    except Exception as e:  # Zenoh errors and the like
        print(f"plant_driver: {type(e).__name__}: {e}", file=sys.stderr)
    finally:
        if session is not None:
            session.close()
    return 1


if __name__ == "__main__":
    sys.exit(main())
