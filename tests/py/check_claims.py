"""Checks a study's claims.json against its table.csv and prints the claims.

    python3 tests/py/check_claims.py STUDY_DIR

Every count and every pair's verdict must be what the table's means and sds say
(schemas/claims.md); exits non-zero otherwise.
"""
import csv
import json
import sys

d = sys.argv[1]
claims = json.load(open(f"{d}/claims.json"))
assert claims["format"] == "cf-scan/claims" and claims["version"] == 1, claims.get("format")
table = {}
for r in csv.DictReader(open(f"{d}/table.csv")):
    table[(r["pair_id"], r["policy"], r["metric"])] = (float(r["mean"]), float(r["sd"]))
pairs = sorted({k[0] for k in table if k[1] != "human"})
assert claims["pairs"] == len(pairs), (claims["pairs"], len(pairs))
assert len(claims["claims"]) == 5
for c in claims["claims"]:
    col = {"mean over runs": 0, "sd over runs": 1}[c["statistic"]]
    above = {"a > b": True, "a < b": False}[c["holds_when"]]
    yes = set()
    for p in pairs:
        a = table[(p, c["a"], c["metric"])][col]
        b = table[(p, c["b"], c["metric"])][col]
        if (a > b) if above else (a < b):
            yes.add(p)
    assert set(c["supporting_pairs"]) == yes, (c["id"], c["supporting_pairs"], sorted(yes))
    assert c["supporting"] == len(yes) and c["compared"] == len(pairs) - len(c["not_compared_pairs"])
    assert len(c["supporting_pairs"]) + len(c["other_pairs"]) == c["compared"]
    print(f"  {c['supporting']} of {c['compared']} test pairs: {c['claim']}")
print(f"claims.json agrees with table.csv ({len(pairs)} pairs)")
