#!/usr/bin/env python3
"""Fleet logs written by an independent writer (the official Python `mcap` 1.6 package with
`mcap-protobuf-support`) read correctly by cf-scan, and cf-scan's own logs read by the Python
reader without complaint.

usage: fleet_python.py CF_SCAN_BINARY WORKDIR

Writes one synthetic 20 Hz drive with jittered time stamps (two leaders in turn) as:
protobuf zstd / lz4 with small chunks / uncompressed, JSON unchunked and summary-less, and JSON
with messages out of time order. The protobuf messages carry fields cf-scan does not know (the
schema adds them) and number them as fleet.proto does. cf-scan must give, for every variant, the
same pairs, and values equal to linear interpolation of the written samples onto the 5 Hz grid
(numpy.interp), to 1e-9.
"""
import json
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.writer import Writer as PbWriter

F = descriptor_pb2.FieldDescriptorProto


def classes():
    fdp = descriptor_pb2.FileDescriptorProto(name="fleet_py.proto", package="cf_scan.fleet", syntax="proto3")
    def msg(name, fields):
        m = fdp.message_type.add(name=name)
        for fname, num, typ, *rest in fields:
            f = m.field.add(name=fname, number=num, type=typ, label=F.LABEL_OPTIONAL)
            if rest:
                f.label = F.LABEL_REPEATED
                f.type_name = rest[0]
    # As fleet.proto, plus fields cf-scan does not know (driver, confidence).
    msg("EgoState", [("stamp_ns", 1, F.TYPE_INT64), ("vehicle_id", 2, F.TYPE_STRING), ("speed", 3, F.TYPE_DOUBLE),
                     ("accel", 4, F.TYPE_DOUBLE), ("lane_id", 5, F.TYPE_INT64), ("length", 6, F.TYPE_DOUBLE),
                     ("driver", 7, F.TYPE_STRING)])
    msg("TrackedObject", [("track_id", 1, F.TYPE_INT64), ("class", 2, F.TYPE_STRING), ("lane_id", 3, F.TYPE_INT64),
                          ("in_ego_lane", 4, F.TYPE_BOOL), ("gap", 5, F.TYPE_DOUBLE), ("speed", 6, F.TYPE_DOUBLE),
                          ("accel", 7, F.TYPE_DOUBLE), ("length", 8, F.TYPE_DOUBLE), ("confidence", 9, F.TYPE_FLOAT)])
    msg("ObjectList", [("stamp_ns", 1, F.TYPE_INT64), ("objects", 2, F.TYPE_MESSAGE, ".cf_scan.fleet.TrackedObject")])
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    get = lambda n: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"cf_scan.fleet.{n}"))
    return get("EgoState"), get("ObjectList"), get("TrackedObject")


def drive():
    """(t_ns, ego dict, objects list) at 20 Hz with jitter; leader 5 for 40 s, then 9."""
    rng = random.Random(7)
    out = []
    for k in range(1600):
        t = k * 0.05 + rng.uniform(-0.004, 0.004) if k else 0.0
        ns = int(round(t * 1e9))
        t = ns * 1e-9
        v = 22.0 + 3.0 * np.sin(t / 9.0)
        ego = {"stamp_ns": ns, "vehicle_id": "py-veh-3", "speed": v, "accel": 3.0 / 9.0 * np.cos(t / 9.0),
               "lane_id": 2, "length": 4.7}
        lead = 5 if t < 40.0 else 9
        gap = 25.0 + 6.0 * np.sin(t / 5.0) if lead == 5 else 18.0 + 0.2 * (t - 40.0)
        objs = [
            {"track_id": lead, "class": "car", "lane_id": 2, "in_ego_lane": True, "gap": gap,
             "speed": v + 0.4 * np.cos(t / 5.0), "accel": 0.1, "length": 4.4},
            {"track_id": 77, "class": "truck", "lane_id": 1, "in_ego_lane": False, "gap": 5.0,
             "speed": 20.0, "accel": 0.0, "length": 12.0},
            {"track_id": 78, "class": "car", "lane_id": 2, "in_ego_lane": True, "gap": -15.0,
             "speed": v, "accel": 0.0, "length": 4.0},
        ]
        out.append((ns, ego, objs))
    return out


def expected(samples, rate=5.0, max_hole=0.5):
    """Pairs as cf-scan defines them, computed independently with numpy."""
    t = np.array([s[0] for s in samples]) * 1e-9
    lead = np.array([s[2][0]["track_id"] for s in samples])
    pairs = []
    for track in (5, 9):
        idx = np.where(lead == track)[0]
        tt = t[idx]
        grid = tt[0] + np.arange(int(np.floor((tt[-1] - tt[0]) * rate + 1e-6)) + 1) / rate
        col = lambda f: np.interp(grid, tt, [f(samples[i]) for i in idx])
        pairs.append({
            "t_s": grid,
            "v_foll": col(lambda s: s[1]["speed"]),
            "gap": col(lambda s: s[2][0]["gap"]),
            "v_lead": col(lambda s: s[2][0]["speed"]),
        })
    return pairs


def main():
    binary, work = sys.argv[1], Path(sys.argv[2])
    work.mkdir(parents=True, exist_ok=True)
    Ego, Lst, Obj = classes()
    samples = drive()
    files = {}
    for name, comp, chunk in [("pb_zstd", CompressionType.ZSTD, 1 << 20), ("pb_lz4_small_chunks", CompressionType.LZ4, 4096),
                              ("pb_none", CompressionType.NONE, 1 << 16)]:
        p = work / f"{name}.mcap"
        with open(p, "wb") as f:
            w = PbWriter(f, chunk_size=chunk, compression=comp)
            for ns, e, objs in samples:
                w.write_message("/ego/state", Ego(driver="anon", **e), log_time=ns, publish_time=ns)
                w.write_message("/perception/objects",
                                Lst(stamp_ns=ns, objects=[Obj(confidence=0.9, **o) for o in objs]),
                                log_time=ns, publish_time=ns)
            w.finish()
        files[name] = p
    for name, order in [("json_unchunked_no_summary", "time"), ("json_out_of_order", "shuffled")]:
        p = work / f"{name}.mcap"
        msgs = []
        for k, (ns, e, objs) in enumerate(samples):
            msgs.append((ns, "/ego/state", json.dumps(e)))
            msgs.append((ns, "/perception/objects", json.dumps({"stamp_ns": ns, "objects": objs})))
        if order == "shuffled":
            rng = random.Random(3)
            blocks = {}
            for m in msgs:
                blocks.setdefault(m[0] // 2_000_000_000, []).append(m)
            msgs = [m for b in sorted(blocks) for m in rng.sample(blocks[b], len(blocks[b]))]
        with open(p, "wb") as f:
            if order == "time":
                w = Writer(f, use_chunking=False, index_types=IndexType.NONE, repeat_channels=False,
                           repeat_schemas=False, use_statistics=False, use_summary_offsets=False)
            else:
                w = Writer(f, chunk_size=8192, compression=CompressionType.ZSTD)
            w.start(profile="", library="fleet_python.py")
            chans = {}
            for topic, schema in [("/ego/state", "fleet-ego-state"), ("/perception/objects", "fleet-object-list")]:
                sid = w.register_schema(name=f"cf_scan.fleet.{schema}", encoding="jsonschema", data=b"{}")
                chans[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            for k, (ns, topic, data) in enumerate(msgs):
                w.add_message(channel_id=chans[topic], log_time=ns, publish_time=ns, sequence=k, data=data.encode())
            w.finish()
        files[name] = p

    want = expected(samples)
    for name, p in files.items():
        out = work / f"{name}.parquet"
        r = subprocess.run([binary, "pairs", str(p), "--out", str(out), "--quiet"], capture_output=True, text=True)
        assert r.returncode == 0, (name, r.stderr)
        df = pq.read_table(out).to_pandas()
        got = [g for _, g in sorted(df.groupby("leader_id"), key=lambda x: x[0])]
        assert [int(g.leader_id.iloc[0]) for g in got] == [5, 9], (name, df.pair_id.unique())
        for g, e in zip(got, want):
            assert len(g) == len(e["t_s"]), (name, len(g), len(e["t_s"]))
            for c in ["t_s", "v_foll", "gap", "v_lead"]:
                d = np.max(np.abs(g[c].to_numpy() - e[c]))
                assert d < 1e-9, (name, c, d)
            assert np.allclose(g.dv, g.v_foll - g.v_lead, atol=1e-12)
        assert (df.recording == "py-veh-3").all() and (df.follower_id == 3).all()
        print(f"{name}: {df.pair_id.nunique()} pairs, {len(df)} frames, equal to numpy.interp of the written samples")

    # cf-scan's own logs, read by the Python reader with its protobuf decoder.
    synth = work / "synth"
    logs = work / "cf-logs"
    subprocess.run([binary, "synth", "--out", str(synth), "--minutes", "0.5", "--quiet"], check=True, capture_output=True)
    for enc in ["protobuf", "json"]:
        d = logs / enc
        subprocess.run([binary, "convert", str(synth), "--to", "mcap", "--encoding", enc, "--out", str(d), "--quiet"],
                       check=True, capture_output=True)
        n = 0
        for p in sorted(d.glob("*.mcap"))[:40]:
            with open(p, "rb") as f:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                summary = reader.get_summary()
                assert summary is not None and summary.statistics.message_count > 0
                for schema, channel, message, decoded in reader.iter_decoded_messages() if enc == "protobuf" else (
                        (s, c, m, json.loads(m.data)) for s, c, m in reader.iter_messages()):
                    if channel.topic == "/ego/state":
                        v = decoded.speed if enc == "protobuf" else decoded["speed"]
                        assert v >= 0.0
                    n += 1
        print(f"cf-scan {enc} logs: {n} messages read by the Python mcap reader")


if __name__ == "__main__":
    main()
