"""A refactor's behaviour check: the metrics of 26 runs (4 stabilization scenarios x 6 controllers, the thesis'
stacks, predictive and the oracle, plus two joint experiments; seed 3; wall-clock and provenance keys dropped) as
one JSON file. Run it on two checkouts and compare the files byte for byte (cmp): a change that must not move the
physics leaves them identical.

    PYTHONPATH=$PWD .venv/bin/python bench/metrics_fingerprint.py /tmp/after.json && cmp /tmp/before.json /tmp/after.json
"""
import json, sys
import twin.run as tr
#: what differs between checkouts or machines without the physics moving
DROPPED = ("wall_s", "realtime_factor", "placement", "realtime_factor_end_to_end", "wall_end_to_end_s", "provenance")
out = {}
for scen, dur in (("boat", 20), ("boat-abeam", 20), ("shakespear", 15), ("robot-arm", 15), ("step-tilt-20", 4), ("sine-pan-1.0hz", 6)):
    ctrls = ("thesis", "thesis-ff", "thesis-cascade", "thesis-complementary", "predictive", "oracle") if not scen.startswith(("step", "sine")) else ("pid-joint",)
    for c in ctrls:
        r = tr.run(scen, controller=c, duration_s=dur, seed=3)
        m = {k: v for k, v in r.metrics.items() if k not in DROPPED}
        out[f"{scen}/{c}"] = m
        print(scen, c, m.get("los_error_deg"), flush=True)
json.dump(out, open(sys.argv[1], "w"), indent=1, sort_keys=True)
