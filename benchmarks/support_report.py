"""Body-support penetration and holds on 8 scenes (mug, bottle, cup, box; starts 0.9-2.8 m)
with the default table, the support terms on ("after") or off ("before": weights 0 in the
GNet and MNet refinements and foot planting), 2 samples each (issue 15, item 2).

    PYTHONPATH=. python benchmarks/support_report.py before|after OUT.json

Writes OUT.json (the per-motion evaluate figures) and the motions beside it
(``<mode>_<scene>_<sample>.npz``); prints one line per motion and a summary.
"""
import json
import math
import sys
import time
from pathlib import Path

import torch

from goalgrasp.body import create_body
from goalgrasp.evaluate.motion_eval import motion_metrics
from goalgrasp.motion import save_motion
from goalgrasp.pipeline import generate
from goalgrasp.refine.foot_contact import FootPlantConfig
from goalgrasp.refine.gnet_refine import GNetRefineConfig
from goalgrasp.refine.mnet_refine import MNetRefineConfig

torch.set_num_threads(1)
mode, out = sys.argv[1], sys.argv[2]
w = 0.0 if mode == "before" else None
kw = {} if w is None else dict(gnet_refine_config=GNetRefineConfig(support=0.0),
                                refine_config=MNetRefineConfig(support=0.0),
                                plant_config=FootPlantConfig(support=0.0))
# (object, bottom height m, object yaw deg, start distance m, start bearing deg)
SCENES = [("mug", 0.80, 0, 1.0, 180), ("mug", 0.75, 90, 2.5, 150), ("bottle", 0.85, 0, 1.2, 200),
          ("bottle", 0.70, 30, 2.2, 180), ("box", 0.80, 20, 0.9, 170), ("box", 0.95, 0, 2.0, 220),
          ("cup", 0.65, 0, 1.5, 180), ("box", 0.75, 45, 2.8, 190)]
body = create_body("anny")
rows = []
for k, (name, z, yaw, dist, bearing) in enumerate(SCENES):
    pos = (0.6, 0.0, z)
    b = math.radians(bearing)
    start = (pos[0] + dist * math.cos(b), pos[1] + dist * math.sin(b))
    t = time.time()
    ms = generate(name, pos, math.radians(yaw), start_position=start, samples=2, seed=k,
                  body=body, progress=False, **kw)
    for i, m in enumerate(ms):
        r = motion_metrics(m, body)
        r.update(scene=k, object=name, dist=dist, sample=i, seconds=time.time() - t)
        rows.append(r)
        save_motion(Path(out).parent / f"{mode}_{k}_{i}.npz", m)
        print(json.dumps({x: r[x] for x in ("scene", "object", "dist", "support_penetration_mm",
                                             "holds", "penetration_mm", "seconds")}), flush=True)
json.dump(rows, open(out, "w"), indent=1, default=float)
ok = sum(r["support_ok"] for r in rows)
worst = max(r["support_penetration_mm"] for r in rows)
print(mode, "support<=1cm", ok, "/", len(rows), "worst mm", worst,
      "holds", sum(r["holds"] for r in rows), "/", len(rows))
