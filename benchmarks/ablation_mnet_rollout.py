"""A toy comparison of teacher forcing and MNet roll-out training (issue 15), on the CPU.

Data: 32 synthetic glides of 3 s (``bench_mnet_rollout.glide``: a standing body gliding 1 m
while its joints sway; 24 training, 8 validation sequences; not real walks). A small MNet
(width 128, one block) is trained twice per seed through the command line, the same settings
but ``--rollout-steps``: 0 (teacher forcing) and 3 (share 1 from epoch 2, ramped over 2
epochs); both log the validation roll-out of the 8 validation sequences over their 2.9 s.
Prints, per run and epoch, the teacher-forced validation V2V and the roll-out's
(``val_rollout_vertex_error``, ``_end``, ``_1s``, foot sliding, tilt). A sanity check of the
machinery at toy scale, not a measurement of what roll-out training does to real walks.

    python benchmarks/ablation_mnet_rollout.py [--out /tmp/mnet_rollout_ablation]
        [--epochs 8] [--max-steps 15] [--seeds 0 1]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mnet_rollout import glide  # noqa: E402

from goalgrasp.body import create_body  # noqa: E402
from goalgrasp.data import save_sequence  # noqa: E402
from goalgrasp.train.mnet import main as train_main  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("/tmp/mnet_rollout_ablation"))
    parser.add_argument("--epochs", type=int, default=8)
    parser.add_argument("--max-steps", type=int, default=15)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    args = parser.parse_args()
    torch.set_num_threads(1)
    root = args.out
    if not (root / "m").exists():
        body = create_body("anny")
        for i in range(32):
            seq = glide(body, i, 90)
            (root / "m" / seq.split).mkdir(parents=True, exist_ok=True)
            save_sequence(root / "m" / seq.split / f"s{i:03d}.npz", seq)
    common = ["--data", str(root / "m"), "--features", str(root / "f"), "--epochs",
              str(args.epochs), "--max-steps", str(args.max_steps), "--batch-size", "32",
              "--width", "128", "--blocks", "1", "--frame-width", "64", "--threads", "1",
              "--quiet", "--rollout-val-sequences", "8", "--rollout-val-seconds", "2.9",
              "--lr", "2e-3"]
    runs = (("teacher", ["--rollout-steps", "0"]),
            ("rollout", ["--rollout-steps", "3", "--rollout-share", "1", "--rollout-start", "2",
                         "--rollout-ramp", "2"]))
    for name, extra in runs:
        for seed in args.seeds:
            out = root / f"{name}{seed}"
            if train_main(common + ["--out", str(out), "--seed", str(seed)] + extra) != 0:
                raise SystemExit(f"training {name} seed {seed} failed")
            for r in json.loads((out / "history.json").read_text()):
                print(f"{name} seed {seed} epoch {r['epoch']}: teacher-forced "
                      f"{r['val_vertex_error']:.2f} cm, roll-out "
                      f"{r['val_rollout_vertex_error']:.2f} cm (end "
                      f"{r['val_rollout_vertex_error_end']:.2f}, 1 s "
                      f"{r.get('val_rollout_vertex_error_1s', float('nan')):.2f}), sliding "
                      f"{r['val_rollout_foot_sliding']:.1f} % (truth "
                      f"{r['val_rollout_foot_sliding_truth']:.1f}), tilt "
                      f"{r['val_rollout_tilt_error']:.2f} deg", flush=True)


if __name__ == "__main__":
    main()
