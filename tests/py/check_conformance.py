#!/usr/bin/env python3
"""Reads the official MCAP conformance files with `cf-scan inspect --json` and compares message
counts, channels, schemas, attachments and metadata with each file's expectation (.json beside
it), then checks that `cf-scan scan` on them ends cleanly with "no car-following topics".

usage: check_conformance.py CF_SCAN_BINARY CONFORMANCE_DIR
"""
import json
import subprocess
import sys
import tempfile
from pathlib import Path


def expected(records):
    schemas, channels, msgs, att, meta = {}, {}, 0, [], []
    per_channel = {}
    for r in records:
        f = dict(r["fields"])
        t = r["type"]
        if t == "Schema":
            schemas[int(f["id"])] = (f["name"], f["encoding"])
        elif t == "Channel":
            channels[int(f["id"])] = (f["topic"], f["message_encoding"], int(f["schema_id"]))
        elif t == "Message":
            msgs += 1
            c = int(f["channel_id"])
            per_channel[c] = per_channel.get(c, 0) + 1
        elif t == "Attachment":
            att.append(f["name"])
        elif t == "Metadata":
            meta.append(f["name"])
    chans = sorted(
        (topic, enc, schemas.get(sid, ("", ""))[0], schemas.get(sid, ("", ""))[1], per_channel.get(cid, 0))
        for cid, (topic, enc, sid) in channels.items())
    return msgs, chans, sorted(att), sorted(meta)


def main():
    binary, root = sys.argv[1], Path(sys.argv[2])
    files = sorted(root.glob("*/*.mcap"))
    assert files, f"no .mcap files under {root}"
    out = subprocess.run([binary, "inspect", "--json", *map(str, files)], capture_output=True, text=True)
    got = [json.loads(l) for l in out.stdout.splitlines() if l.startswith("{")]
    assert len(got) == len(files), (len(got), len(files), out.stderr[-2000:])
    bad = []
    for f, g in zip(files, got):
        exp = json.load(open(f.with_suffix(".json")))
        msgs, chans, att, meta = expected(exp["records"])
        gch = sorted((c["topic"], c["message_encoding"], c["schema_name"], c["schema_encoding"], c["message_count"])
                     for c in g["channels"])
        if g["error"] is not None or g["warnings"] or g["truncated"]:
            bad.append((f.name, "error/warnings", g["error"], g["warnings"]))
        elif (g["message_count"], gch, sorted(g["attachments"]), sorted(g["metadata"])) != (msgs, chans, att, meta):
            bad.append((f.name, g["message_count"], gch, msgs, chans))
        elif g["car_following"]:
            bad.append((f.name, "car_following"))
    if bad:
        print(f"conformance: {len(bad)} of {len(files)} files disagree, e.g.", bad[:5])
        sys.exit(1)
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run([binary, "scan", *map(str, files), "--out", f"{tmp}/out", "--quiet"],
                           capture_output=True, text=True)
        err = r.stderr
        assert r.returncode != 0 and "no car-following topics" in err and "panicked" not in err, err[-3000:]
        assert not Path(f"{tmp}/out").exists()
    print(f"conformance: {len(files)} official MCAP files read; message counts, channels, schemas, "
          f"attachments and metadata agree; scan ends with 'no car-following topics'")


if __name__ == "__main__":
    main()
