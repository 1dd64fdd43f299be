"""The real-human gait reference: gait figures of the CMU walking clips, at 30 fps.

    python benchmarks/gait_reference.py [--cmu ../shared/data/mocap/cmu] [--fps 30]

Prints one row per clip (``goalgrasp.data.mocap.cmu_reference``: pelvis = root joint, feet =
ankle/toe means, foot sliding on the foot joints), the median over all clips and over those on
level ground, then the literature ranges the reports quote. ``02_06`` (bend and lift) is no
walk and is left out.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from goalgrasp.data.mocap import cmu_reference
from goalgrasp.metrics import HUMAN_GAIT_REFERENCE, HUMAN_REACH_REFERENCE

COLUMNS = (
    ("walk_speed_m_s", "speed m/s", "{:.2f}"),
    ("step_length_m", "step m", "{:.3f}"),
    ("cadence_steps_min", "cadence /min", "{:.1f}"),
    ("pelvis_vertical_range_m", "pelvis z m", "{:.3f}"),
    ("n_steps", "steps", "{:.0f}"),
    ("n_measured_steps", "measured", "{:.0f}"),
    ("walk_duration_s", "walk s", "{:.2f}"),
    ("contact_share", "contact", "{:.2f}"),
    ("foot_sliding_pct", "sliding %", "{:.1f}"),
)


def main() -> None:
    default = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "cmu"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cmu", type=Path, default=default, help="folder of the CMU clips")
    parser.add_argument("--fps", type=float, default=30.0, help="frame rate to measure at")
    args = parser.parse_args()
    start = time.perf_counter()
    table = cmu_reference(args.cmu, args.fps)
    seconds = time.perf_counter() - start
    header = "| clip | " + " | ".join(label for _, label, _ in COLUMNS) + " |"
    print(header)
    print("|" + " --- |" * (len(COLUMNS) + 1))
    for clip, row in table.items():
        cells = [fmt.format(row[key]) for key, _, fmt in COLUMNS]
        print(f"| {clip} | " + " | ".join(cells) + " |")
    print(f"\n{len(table) - 2} clips at {args.fps:g} fps in {seconds:.1f} s "
          "(03_*: uneven terrain, left out of median_level).")
    print("literature (" + HUMAN_GAIT_REFERENCE["source"] + "):")
    for key, value in HUMAN_GAIT_REFERENCE.items():
        if key != "source":
            print(f"  {key}: {value[0]:g} - {value[1]:g}")
    print("reach (" + HUMAN_REACH_REFERENCE["source"] + ")")


if __name__ == "__main__":
    main()
