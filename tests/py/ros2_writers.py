#!/usr/bin/env python3
"""ROS 2 logs (MCAP, CDR) written by two independent Python writers read by cf-scan as the same
drives as its own fleet logs, and cf-scan's own ROS 2 logs read by the two Python decoders.

usage: ros2_writers.py CF_SCAN_BINARY WORKDIR

Why: cf-scan's ROS 2 reader decodes CDR from the schema text and finds the leader from geometry
(poses of an Autoware TrackedObjects list against the ego's nav_msgs/Odometry). Its own tests
use its own writer; this check feeds it files from the official writers instead.

1. `cf-scan synth` (1 min, seed 5) and `cf-scan convert --to mcap --encoding json` give one
   own-format log per highD vehicle; `cf-scan pairs` on them is the reference.
2. The 8 own logs with the most pair frames (ties: by name) are written again as ROS 2 MCAP,
   same stem (pair ids are built from it), by
   - `mcap-ros2-support` (`mcap_ros2.writer.Writer`: its own CDR encoder from the schema text);
   - `rosbags`: its CDR serialiser (`Typestore.serialize_cdr`, types from `get_types_from_msg`)
     in an MCAP container from the `mcap` writer. Not `rosbags.rosbag2.Writer`: its MCAP storage
     writes only its own `rosbag2` metadata record, and the ego's dimensions travel in a
     `vehicle_info` metadata record;
   each with the objects in the `map` frame and in `base_link`. Topics, frames and fields as in
   schemas/ros2 and the conventions below. Each object list also holds a car in the next lane
   5 m ahead of the ego's front bumper and an oncoming car 40 m ahead in the opposite lane:
   neither may become a leader.
   Every message of the first 20 s of one file per variant is decoded back with both `mcap_ros2`'s decoder and
   rosbags' `deserialize_cdr`, and the own-format values (speeds, accelerations, track ids,
   classes, lengths, net gaps from the geometry) must come back.
3. `cf-scan pairs` on each ROS 2 directory must give every own-format frame (merge on pair_id
   and frame, same row count) with t_s, v_foll, a_foll, v_lead, a_lead, dv, gap within 1e-6.
4. `cf-scan convert --format ros2` output: every message of a few files decodes with both
   `mcap_ros2` and rosbags.

Conventions (the ones cf-scan's ROS 2 reader implements):
- `/localization/kinematic_state` nav_msgs/msg/Odometry, frame `map`, child `base_link`:
  position (x_e, 0, 0), identity orientation (the road runs along +x), twist.linear.x = speed.
  x_e integrates the own speed by the trapezoid rule from 0 at the first message.
- `/localization/acceleration` geometry_msgs/msg/AccelWithCovarianceStamped, frame `base_link`,
  accel.linear.x = own accel.
- `/perception/object_recognition/tracking/objects` autoware_perception_msgs/msg/TrackedObjects,
  frame `map` or `base_link` (then positions are relative to the ego pose).
- header.stamp = the own stamp_ns; MCAP log and publish time = stamp_ns.
- MCAP metadata `vehicle_info` (Autoware's names, metres, `repr(float)`): wheel_base = 0.6 L,
  front_overhang = 0.2 L, rear_overhang = L - wheel_base - front_overhang, vehicle_width 1.9,
  wheel_tread 1.6, left/right_overhang 0.15, vehicle_height 1.5; base_link is the rear axle, so
  the front bumper is wheel_base + front_overhang ahead of it and the rear bumper rear_overhang
  behind it.
- Objects: uuid = track id as uint64 little-endian in bytes 0..8; one classification (car: CAR,
  truck: TRUCK, else UNKNOWN), probability 1; BOUNDING_BOX (length, 1.8, 1.5); yaw 0; twist and
  acceleration in the object's frame. The own net gap g (bumper to bumper, positive ahead) puts
  an object ahead (g >= 0) with its rear at front bumper + g, one behind (g < 0) with its front
  at rear bumper + g (as cf-scan's own writer defines g). y = 0 when the own object is in the
  ego's lane (in_ego_lane, or the same known lane id), else (ego lane - object lane) * 3.75 m.
"""
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

SCHEMAS = Path(__file__).resolve().parents[2] / "schemas" / "ros2"
ODOM, ACCEL, OBJS = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/AccelWithCovarianceStamped",
                     "autoware_perception_msgs/msg/TrackedObjects")
TOPIC = {ODOM: "/localization/kinematic_state", ACCEL: "/localization/acceleration",
         OBJS: "/perception/object_recognition/tracking/objects"}
LANE_W = 3.75
LABEL = {"car": 1, "truck": 2}  # ObjectClassification: UNKNOWN 0, CAR 1, TRUCK 2
COLS = ["t_s", "v_foll", "a_foll", "v_lead", "a_lead", "dv", "gap"]
N_DRIVES = 8
PARALLEL_ID, ONCOMING_ID = 900001, 900002


def schema_text(ros_type):
    return (SCHEMAS / (ros_type.replace("/", "__") + ".msg")).read_text()


def rosbags_types(ros_type, text):
    """rosbags' type definitions of a concatenated ros2msg text."""
    parts = text.split("=" * 80 + "\n")
    types = dict(get_types_from_msg(parts[0], ros_type))
    for part in parts[1:]:
        head, body = part.split("\n", 1)
        assert head.startswith("MSG: "), head
        pkg, name = head[5:].strip().split("/")
        types.update(get_types_from_msg(body, f"{pkg}/msg/{name}"))
    return types


def typestore():
    ts = get_typestore(Stores.EMPTY)
    for t in (ODOM, ACCEL, OBJS):
        ts.register(rosbags_types(t, schema_text(t)))
    return ts


def run(binary, *args):
    """Exit code and the first error line (else the last line) of a cf-scan run."""
    r = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
    lines = (r.stderr.strip() or r.stdout.strip()).splitlines() or [""]
    return r.returncode, [next((x for x in lines if "error" in x), lines[-1])]


# --- the drive, as the ROS 2 messages say it -------------------------------------------------

def read_own(path):
    """[(stamp_ns, ego, objects)] of an own-format JSON log, by time."""
    ego, objs = {}, {}
    with open(path, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages():
            d = json.loads(m.data)
            ns = int(d.get("stamp_ns") or m.log_time)
            (ego if ch.topic == "/ego/state" else objs)[ns] = d if ch.topic == "/ego/state" else d["objects"]
    return [(ns, ego[ns], objs.get(ns, [])) for ns in sorted(ego)]


def vehicle_info(length):
    wb, fo = 0.6 * length, 0.2 * length
    return {"wheel_base": wb, "front_overhang": fo, "rear_overhang": length - wb - fo,
            "vehicle_width": 1.9, "wheel_tread": 1.6, "left_overhang": 0.15, "right_overhang": 0.15,
            "vehicle_height": 1.5}


def ros_frames(samples):
    """Per message time: the ego (x, v, a) and the objects as plain dicts in the map frame."""
    lengths = {e["length"] for _, e, _ in samples}
    assert len(lengths) == 1, lengths
    info = vehicle_info(lengths.pop())
    # Parsed back from the metadata strings, as a reader does.
    vi = {k: float(repr(v)) for k, v in info.items()}
    front, rear = vi["wheel_base"] + vi["front_overhang"], vi["rear_overhang"]
    x, out = 0.0, []
    for k, (ns, e, objs) in enumerate(samples):
        if k:
            pns, pe, _ = samples[k - 1]
            x += 0.5 * (pe["speed"] + e["speed"]) * (ns - pns) * 1e-9
        lane = e.get("lane_id", 0)
        obs = []
        for o in objs:
            g, ln = o["gap"], o["length"]
            cx = x + front + g + ln / 2 if g >= 0 else x - rear + g - ln / 2
            ol = o.get("lane_id", 0)
            in_lane = o.get("in_ego_lane", False) or (ol != 0 and ol == lane)
            y = 0.0 if in_lane else ((lane - ol) * LANE_W if ol and lane else 2 * LANE_W)
            obs.append({"id": o["track_id"], "label": LABEL.get(o.get("class", ""), 0), "x": cx, "y": y,
                        "yaw": 0.0, "v": o["speed"], "a": o.get("accel", 0.0), "len": ln})
        obs.append({"id": PARALLEL_ID, "label": 1, "x": x + front + 5.0 + 2.25, "y": 3.6, "yaw": 0.0,
                    "v": e["speed"], "a": 0.0, "len": 4.5})
        obs.append({"id": ONCOMING_ID, "label": 1, "x": x + front + 40.0 + 2.25, "y": -3.6, "yaw": math.pi,
                    "v": 25.0, "a": 0.0, "len": 4.5})
        out.append((ns, {"x": x, "v": e["speed"], "a": e["accel"]}, obs))
    return info, out


def stamp(ns):
    return ns // 1_000_000_000, ns % 1_000_000_000


def quat_yaw(yaw):
    return (0.0, 0.0, 1.0, 0.0) if yaw == math.pi else (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def uuid(track):
    return list(int(track).to_bytes(8, "little") + bytes(8))


def as_dicts(ns, ego, obs, frame):
    """The three messages of one time as nested dicts (field names as in the schemas)."""
    sec, nsec = stamp(ns)
    hdr = lambda fid: {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": fid}
    vec = lambda x=0.0, y=0.0, z=0.0: {"x": x, "y": y, "z": z}
    cov = [0.0] * 36
    odom = {"header": hdr("map"), "child_frame_id": "base_link",
            "pose": {"pose": {"position": vec(ego["x"]), "orientation": dict(zip("xyzw", quat_yaw(0.0)))},
                     "covariance": cov},
            "twist": {"twist": {"linear": vec(ego["v"]), "angular": vec()}, "covariance": cov}}
    accel = {"header": hdr("base_link"),
             "accel": {"accel": {"linear": vec(ego["a"]), "angular": vec()}, "covariance": cov}}
    dx = ego["x"] if frame == "base_link" else 0.0
    objects = []
    for o in obs:
        objects.append({
            "object_id": {"uuid": uuid(o["id"])},
            "existence_probability": 1.0,
            "classification": [{"label": o["label"], "probability": 1.0}],
            "kinematics": {
                "pose_with_covariance": {"pose": {"position": vec(o["x"] - dx, o["y"]),
                                                  "orientation": dict(zip("xyzw", quat_yaw(o["yaw"])))},
                                         "covariance": cov},
                "twist_with_covariance": {"twist": {"linear": vec(o["v"]), "angular": vec()}, "covariance": cov},
                "acceleration_with_covariance": {"accel": {"linear": vec(o["a"]), "angular": vec()},
                                                 "covariance": cov},
                "orientation_availability": 2,  # AVAILABLE
                "is_stationary": False},
            "shape": {"type": 0, "footprint": {"points": []}, "dimensions": vec(o["len"], 1.8, 1.5)},
        })
    return {ODOM: odom, ACCEL: accel, OBJS: {"header": hdr(frame), "objects": objects}}


def to_rosbags(ts, typename, d):
    """A nested dict as rosbags message objects (primitive arrays as numpy arrays)."""
    cls = ts.types[typename]
    _, fields = ts.fielddefs[typename]
    kw = {}
    for name, (kind, spec) in fields:
        v = d[name]
        if kind == 2:  # a message
            kw[name] = to_rosbags(ts, spec, v)
        elif kind in (3, 4):  # array / sequence
            sub_kind, sub = spec[0]
            if sub_kind == 1:
                kw[name] = np.array(v, dtype={"float64": np.float64, "uint8": np.uint8, "float32": np.float32}[sub[0]])
            else:
                kw[name] = [to_rosbags(ts, sub, x) for x in v]
        else:
            kw[name] = v
    return cls(**kw)


def write_mcap_ros2(path, info, frames, frame):
    with open(path, "wb") as f:
        w = Ros2Writer(f, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        schemas = {t: w.register_msgdef(t, schema_text(t)) for t in (ODOM, ACCEL, OBJS)}
        w.add_metadata("vehicle_info", {k: repr(v) for k, v in info.items()})
        for ns, ego, obs in frames:
            for t, msg in as_dicts(ns, ego, obs, frame).items():
                w.write_message(TOPIC[t], schemas[t], msg, log_time=ns, publish_time=ns)
        w.finish()


def write_rosbags(path, info, frames, frame, ts):
    from importlib.metadata import version
    with open(path, "wb") as f:
        w = McapWriter(f, chunk_size=256 * 1024, compression=CompressionType.LZ4)
        w.start(profile="ros2", library=f"rosbags-{version('rosbags')} CDR, mcap-{version('mcap')}")
        chans = {}
        for t in (ODOM, ACCEL, OBJS):
            sid = w.register_schema(name=t, encoding="ros2msg", data=schema_text(t).encode())
            chans[t] = w.register_channel(topic=TOPIC[t], message_encoding="cdr", schema_id=sid,
                                          metadata={"offered_qos_profiles": ""})
        w.add_metadata("vehicle_info", {k: repr(v) for k, v in info.items()})
        seq = 0
        for ns, ego, obs in frames:
            for t, msg in as_dicts(ns, ego, obs, frame).items():
                data = ts.serialize_cdr(to_rosbags(ts, t, msg), t)
                w.add_message(channel_id=chans[t], log_time=ns, publish_time=ns, sequence=seq, data=bytes(data))
                seq += 1
        w.finish()


# --- reading back -----------------------------------------------------------------------------

def get(o, *names):
    for n in names:
        o = o[n] if isinstance(o, dict) else getattr(o, n)
    return o


def decoded(path, ts, end_time=None):
    """(topic, log_time, mcap_ros2 message, rosbags message) of every message (before
    `end_time`, ns); the metadata records."""
    factory = DecoderFactory()
    with open(path, "rb") as f:
        r = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        msgs = [(c.topic, m.log_time, factory.decoder_for(c.message_encoding, s)(m.data),
                 ts.deserialize_cdr(m.data, s.name)) for s, c, m in r.iter_messages(ending_before=end_time)]
    return msgs, meta


def check_read_back(path, samples, frame, ts, seconds=20):
    """Both decoders give back the own-format values of every message of the first `seconds`
    of `path` (all of it takes long in pure Python)."""
    msgs, meta = decoded(path, ts, end_time=samples[0][0] + int(seconds * 1e9))
    vi = {k: float(v) for k, v in meta["vehicle_info"].items()}
    assert vi == vehicle_info(samples[0][1]["length"]), vi
    front, rear = vi["wheel_base"] + vi["front_overhang"], vi["rear_overhang"]
    by_time = {ns: (e, objs) for ns, e, objs in samples}
    odom_x, n = {}, 0
    for topic, t, a, b in msgs:
        e, objs = by_time[t]
        for m in (a, b):
            sec, nsec = get(m, "header", "stamp", "sec"), get(m, "header", "stamp", "nanosec")
            assert sec * 1_000_000_000 + nsec == t
            if topic == TOPIC[ODOM]:
                assert get(m, "twist", "twist", "linear", "x") == e["speed"]
                assert get(m, "header", "frame_id") == "map" and get(m, "child_frame_id") == "base_link"
                odom_x[t] = get(m, "pose", "pose", "position", "x")
            elif topic == TOPIC[ACCEL]:
                assert get(m, "accel", "accel", "linear", "x") == e["accel"]
        n += 1
    for topic, t, a, b in msgs:
        if topic != TOPIC[OBJS]:
            continue
        e, objs = by_time[t]
        for m in (a, b):
            assert get(m, "header", "frame_id") == frame
            got, lead = {}, None
            for o in get(m, "objects"):
                tid = int.from_bytes(bytes(get(o, "object_id", "uuid"))[:8], "little")
                px = get(o, "kinematics", "pose_with_covariance", "pose", "position", "x")
                ex = 0.0 if frame == "base_link" else odom_x[t]
                ln = get(o, "shape", "dimensions", "x")
                gap_ahead = px - ln / 2 - ex - front
                gap_behind = px + ln / 2 - ex + rear
                got[tid] = (gap_ahead, gap_behind, get(o, "kinematics", "twist_with_covariance", "twist", "linear", "x"),
                            get(o, "kinematics", "acceleration_with_covariance", "accel", "linear", "x"), ln,
                            get(get(o, "classification")[0], "label"))
                py = get(o, "kinematics", "pose_with_covariance", "pose", "position", "y")
                if abs(py) < LANE_W / 2 and gap_ahead > 0 and (lead is None or gap_ahead < lead[1]):
                    lead = (tid, gap_ahead)
            # The leader from the geometry (in the lane, smallest positive gap) is the own one.
            lane = e.get("lane_id", 0)
            own = [(o["gap"], o["track_id"]) for o in objs if o["gap"] > 0 and (
                o.get("in_ego_lane") or (o.get("lane_id", 0) != 0 and o.get("lane_id") == lane))]
            assert (lead and lead[0]) == (min(own)[1] if own else None), (path, t, lead, own)
            assert set(got) == {o["track_id"] for o in objs} | {PARALLEL_ID, ONCOMING_ID}, (t, got.keys())
            for o in objs:
                ga, gb, v, acc, ln, label = got[o["track_id"]]
                g = ga if o["gap"] >= 0 else gb
                assert abs(g - o["gap"]) < 1e-9, (path, t, o, g)
                assert (v, acc, ln, label) == (o["speed"], o["accel"], o["length"], LABEL.get(o["class"], 0))
    return n


# --- the check --------------------------------------------------------------------------------

def compare(own, ros):
    """'' when `ros` has every own-format frame with equal values, else what differs."""
    m = own.merge(ros, on=["pair_id", "frame"], how="inner", suffixes=("", "_r"))
    if not (len(m) == len(own) == len(ros)):
        return (f"rows: own {len(own)}, ROS {len(ros)}, matched {len(m)} "
                f"(own pairs {sorted(own.pair_id.unique())[:3]}..., ROS {sorted(ros.pair_id.unique())[:3]}...)")
    d = {c: float(np.max(np.abs(m[c].to_numpy(float) - m[c + "_r"].to_numpy(float)))) for c in COLS}
    bad = {c: v for c, v in d.items() if not v < 1e-6}
    return f"max |diff| {bad}" if bad else ""


def main():
    binary, work = sys.argv[1], Path(sys.argv[2])
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    ts = typestore()
    failures = []

    # The schema texts themselves: both libraries parse them.
    from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
    for t in (ODOM, ACCEL, OBJS):
        assert t in generate_dynamic(t, schema_text(t)) and t in serialize_dynamic(t, schema_text(t))
        assert t in rosbags_types(t, schema_text(t))

    # 1. Own-format logs and their pairs.
    data, own_dir = work / "data", work / "own"
    subprocess.run([binary, "synth", "--out", data, "--minutes", "1", "--seed", "5", "--quiet"], check=True,
                   capture_output=True)
    subprocess.run([binary, "convert", data, "--to", "mcap", "--encoding", "json", "--out", own_dir, "--quiet"],
                   check=True, capture_output=True)
    rc, msg = run(binary, "pairs", own_dir, "--out", work / "own.parquet", "--quiet")
    assert rc == 0, msg
    own_all = pq.read_table(work / "own.parquet").to_pandas()
    own_all["stem"] = [Path(s).stem for s in own_all.source]
    counts = own_all.groupby("stem").size()
    stems = sorted(counts.index, key=lambda s: (-counts[s], s))[:N_DRIVES]
    own = own_all[own_all.stem.isin(stems)].reset_index(drop=True)
    print(f"own-format logs: {len(counts)} with pairs; checking {', '.join(stems)} "
          f"({own.pair_id.nunique()} pairs, {len(own)} frames)")

    # 2. The same drives from the two writers, in two object frames.
    variants = {}
    for writer in ("mcap_ros2", "rosbags"):
        for frame in ("map", "base_link"):
            d = work / "ros2" / f"{writer}-{frame}"
            d.mkdir(parents=True)
            variants[(writer, frame)] = d
    n_checked = {}
    for stem in stems:
        samples = read_own(own_dir / f"{stem}.mcap")
        info, frames = ros_frames(samples)
        for (writer, frame), d in variants.items():
            p = d / f"{stem}.mcap"
            if writer == "mcap_ros2":
                write_mcap_ros2(p, info, frames, frame)
            else:
                write_rosbags(p, info, frames, frame, ts)
            if stem == stems[0]:
                n_checked[(writer, frame)] = check_read_back(p, samples, frame, ts)
    for (writer, frame), n in n_checked.items():
        print(f"{writer} writer, objects in {frame}: {stems[0]}.mcap read back by mcap_ros2 and rosbags "
              f"({n} messages): own-format values and net gaps recovered")

    # 3. cf-scan on the ROS 2 logs gives the own-format pairs.
    for (writer, frame), d in variants.items():
        out = work / f"pairs-{writer}-{frame}.parquet"
        rc, msg = run(binary, "pairs", d, "--out", out, "--quiet")
        if rc != 0:
            why = f"cf-scan pairs failed: {msg[0]}"
        else:
            why = compare(own, pq.read_table(out).to_pandas())
        name = f"ROS 2 {writer} writer, objects in {frame}"
        if why:
            failures.append(name)
            print(f"FAILED {name}: {why}")
        else:
            print(f"{name}: {len(own)} frames of {own.pair_id.nunique()} pairs equal to the own-format pairs (< 1e-6)")

    # 4. cf-scan's own ROS 2 logs decode with both Python decoders.
    cf = work / "cf-ros2"
    rc, msg = run(binary, "convert", data, "--to", "mcap", "--format", "ros2", "--out", cf, "--quiet")
    if rc != 0:
        failures.append("cf-scan convert --format ros2")
        print(f"FAILED cf-scan convert --format ros2: {msg[0]}")
    else:
        n, files = 0, [cf / f"{s}.mcap" for s in stems[:3]]
        try:
            for p in files:
                msgs, meta = decoded(p, ts)
                assert {t for t, *_ in msgs} == set(TOPIC.values()), (p, {t for t, *_ in msgs})
                assert "vehicle_info" in meta, (p, list(meta))
                n += len(msgs)
            print(f"cf-scan ROS 2 logs: {n} messages of {len(files)} files decoded by mcap_ros2 and rosbags")
        except Exception as e:  # noqa: BLE001 - reported, and the run fails
            failures.append("cf-scan ROS 2 logs decoded")
            print(f"FAILED cf-scan ROS 2 logs decoded by the Python decoders: {type(e).__name__}: {e}")

    if failures:
        sys.exit(f"FAILED: {len(failures)} check(s): {'; '.join(failures)}")


if __name__ == "__main__":
    main()
