"""Real walks for the approach: CMU walks retargeted onto the sequence's body, laid on its path.

:class:`WalkLibrary` reads the CMU walks (Daz-friendly BVH, ``index.json``), leaving out the
held-out subjects :data:`HELD_OUT_SUBJECTS`, the clips in :data:`EXCLUDED_CLIPS` and the slow,
uneven-ground and exaggerated walks, and retargets
a clip onto a body shape on first use (:func:`goalgrasp.synth.mocap_retarget.retarget_clip`,
cached per clip and shape). A :class:`WalkCycle` is one retargeted clip's footprints (one per
contact run, in order of landing), contact timing and anatomical joint angles.

:func:`walk_steps` lays a cycle's steps from a standing start to a goal stance:

1. the clip is cut at a frame where one foot (A) is planted and the other (B) is about to lift:
   B's first step lands on the clip's next footprint, so the first step from standing is one
   step long, not a stride;
2. the clip's footprints are moved rigidly so that A's footprint is on A's start footprint and
   the clip's walking direction (A's stride) along the start heading, then
   bent and stretched gradually (a rotation and scale about that start foot growing with the
   step's share of the walk, so the path turns gently from the start heading) until the n-th
   footprint is the goal footprint of its foot; n is the step count whose stretch is nearest 1;
   a closing step puts the other foot on its goal footprint; from :data:`MIN_TWO_STEPS` of
   travel n >= 2, so at least one footprint between the two stances is the clip's;
3. the timing is the clip's (each lift-off and landing; the first step from rest
   :data:`SLOW_START` times, the closing step :data:`SLOW_CLOSE` times its clip time); a clip
   too short for the walk is extended by repeating its last stride.

The plan (:func:`goalgrasp.synth.walk_plan.plan_motion` with ``steps``) turns these into foot
paths; :func:`gait_track` gives the clip's joint angles and pelvis height on the plan's frames
(the solve's prior for the legs and the arm swing). Without the data folder the corpus keeps the
hand-made gait (``goalgrasp.synth.motions`` warns once).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.limits import joint_limits
from goalgrasp.synth.mocap_plant import contact_runs

__all__ = ["HELD_OUT_SUBJECTS", "EXCLUDED_CLIPS", "default_walk_folder", "WalkCycle",
           "WalkLibrary", "WalkSteps", "walk_steps", "gait_track"]

HELD_OUT_SUBJECTS = (5, 6)
"""CMU subjects never used for the corpus's walks (kept for evaluation)."""
EXCLUDED_CLIPS = ("07_12",)
"""Clips left out: 07_12's file holds no walk."""
MIN_TWO_STEPS = 0.8
"""Meters the feet travel from which the walk takes two clip steps before the closing step
(one footprint from the clip between the start and goal stances)."""
SLOW_START, SLOW_CLOSE = 1.0, 1.1
"""Time stretch of the first step from standing and of the closing step (the clip's own
timing elsewhere; larger stretches made the 2-3 m walks slower than people walk)."""
# Not a level everyday walk; the slow CMU walks (07_04, 07_05, 08_04, 08_11) stoop with bent
# knees, and on short starts their shuffles crouched: every start walks an everyday-pace clip.
_SKIP_WORDS = ("uneven", "exaggerated", "slow")


def default_walk_folder() -> Path:
    """``<checkout>/../shared/data/mocap/cmu_bvh`` (the shared data beside the checkout)."""
    return Path(__file__).resolve().parents[3] / "shared" / "data" / "mocap" / "cmu_bvh"


@dataclass
class WalkCycle:
    """One retargeted walk.

    Attributes (Tc = the clip's frames at ``fps``):
        source: clip id.
        runs: contact runs in order of landing, each (foot 0 left / 1 right, first frame, last
            frame, footprint (x, y, yaw) of the sole centre, m / rad).
        angles: (Tc, J, 3) anatomical joint angles (``joint_limits(body).angles``), rad.
        root_z: (Tc,) root joint height, m.
        fps: frames per second.
    """

    source: str
    runs: list[tuple[int, int, int, np.ndarray]]
    angles: np.ndarray
    root_z: np.ndarray
    fps: float = 30.0


class WalkLibrary:
    """The CMU walks of a folder, retargeted per body shape on first use (module docstring)."""

    def __init__(self, body: BodyModel, folder: Path | str | None = None) -> None:
        self.body = body
        self.folder = Path(folder) if folder is not None else default_walk_folder()
        index = self.folder / "index.json"
        if not index.is_file():
            raise FileNotFoundError(f"no CMU walk index at {index}; lay ../shared/data beside "
                                    "the checkout or pass the cmu_bvh folder")
        entries = json.loads(index.read_text())
        self.clips = tuple(sorted(
            e["clip"] for e in entries
            if "walk" in e["description"] and int(e["subject"]) not in HELD_OUT_SUBJECTS
            and e["clip"] not in EXCLUDED_CLIPS
            and not any(w in e["description"] for w in _SKIP_WORDS)))
        self._cache: dict[tuple[str, bytes], WalkCycle] = {}

    def cycle(self, clip_id: str, shape: torch.Tensor) -> WalkCycle:
        """The clip ``clip_id`` retargeted onto ``shape`` ((S,) or (1, S)), cached."""
        from goalgrasp.data.mocap.skeleton import read_cmu_bvh
        from goalgrasp.synth.mocap_retarget import retarget_clip

        if clip_id not in self.clips:
            raise ValueError(f"clip {clip_id!r} is not in the walk library; use one of "
                             f"{', '.join(self.clips)}")
        shape = torch.as_tensor(shape).reshape(1, -1).to(self.body.dtype)
        key = (clip_id, shape.double().numpy().tobytes())
        if key not in self._cache:
            clip = read_cmu_bvh(self.folder / f"{clip_id}.bvh")
            res = retarget_clip(clip, self.body, shape)
            self._cache[key] = _cycle(self.body, res, clip_id)
        return self._cache[key]

    def choose(self, rng: np.random.Generator) -> str:
        """A clip id, uniformly (every clip of the library walks at an everyday pace)."""
        return self.clips[int(rng.integers(len(self.clips)))]


def _cycle(body: BodyModel, res, clip_id: str) -> WalkCycle:
    regions = body.regions
    soles = [regions.left_sole, regions.right_sole]
    ids = torch.cat(soles).sort().values
    pos = [torch.searchsorted(ids, s.contiguous()) for s in soles]
    shape = res.shape.reshape(1, -1).to(body.dtype)
    rot, trans = res.rotations.to(body.dtype), res.translation.to(body.dtype)
    with torch.no_grad():
        out = body(rot, trans, shape, vertex_ids=ids)
        angles = joint_limits(body).angles(rot)
    ankles = body.roles.pair("ankle")
    runs = []
    for f in (0, 1):
        for a, b in contact_runs(res.contacts[:, f]):
            centre = out.vertices[a:b + 1, pos[f], :2].mean(1).mean(0).double().numpy()
            ankle = out.joints[a:b + 1, ankles[f], :2].mean(0).double().numpy()
            d = centre - ankle
            runs.append((f, a, b, np.array([centre[0], centre[1], math.atan2(d[1], d[0])])))
    runs.sort(key=lambda r: r[1])
    return WalkCycle(clip_id, runs, angles.double().numpy(), trans[:, 2].double().numpy(),
                     res.fps)


@dataclass
class WalkSteps:
    """Footsteps from a clip (module docstring).

    Attributes:
        sequence: (foot, footprint (x, y, yaw)) per footfall, world frame; the last two are the
            goal footprints.
        lift_offs, landings: seconds (plan time) each footfall's foot lifts and lands.
        plan_knots: (K,) plan seconds matched with ``clip_knots`` (K,) clip frames (float,
            possibly beyond the clip: see :func:`gait_track`), increasing.
        cycle: the clip.
        stretch: scale of the last clip step's distance from the start foot.
    """

    sequence: list[tuple[int, np.ndarray]]
    lift_offs: list[float]
    landings: list[float]
    plan_knots: np.ndarray
    clip_knots: np.ndarray
    cycle: WalkCycle
    stretch: float


def _extended(runs: list, k: int) -> tuple[int, float, float, np.ndarray]:
    """Run ``k`` of ``runs``, past the end repeating the last stride: (foot, first frame,
    last frame, footprint)."""
    n = len(runs)
    if k < n:
        f, a, b, fp = runs[k]
        return f, float(a), float(b), fp
    f, a, b, fp = _extended(runs, k - 2)
    _, a2, _, fp2 = _extended(runs, k - 4) if k - 4 >= 0 else (f, a, b, fp)
    step = fp - fp2 if k - 4 >= 0 else np.zeros(3)
    period = a - a2 if k - 4 >= 0 else 30.0
    return f, a + period, b + period, fp + np.array([step[0], step[1], 0.0])


def _rigid(src: np.ndarray, dst: np.ndarray):
    """The 2-D rigid map (as a function of footprints (3,)) taking footprint src onto dst."""
    turn = dst[2] - src[2]
    c, s = math.cos(turn), math.sin(turn)

    def apply(fp: np.ndarray) -> np.ndarray:
        d = fp[:2] - src[:2]
        return np.array([dst[0] + c * d[0] - s * d[1], dst[1] + s * d[0] + c * d[1], fp[2] + turn])
    return apply


def walk_steps(cycle: WalkCycle, start_feet: np.ndarray, goal_feet: np.ndarray,
               rng: np.random.Generator, start_delay: float) -> WalkSteps | None:
    """Footsteps of ``cycle`` from ``start_feet`` to ``goal_feet`` ((2, 3) footprints, left and
    right), the first lift-off ``start_delay`` s in; ``None`` if the clip has under 5
    contact runs or none alternating feet."""
    runs = cycle.runs      # a partial first run still lifts off, a partial last one lands
    ok = [i for i in range(1, len(runs) - 1)
          if runs[i][0] != runs[i - 1][0] and runs[i + 1][0] != runs[i][0]]
    if len(runs) < 5 or not ok:
        return None
    i = ok[int(rng.integers(len(ok)))]
    foot_a = runs[i][0]
    origin = start_feet[foot_a]
    # The clip's walking direction (A's stride) onto the start heading (the feet's mean yaw).
    stride = _extended(runs, i + 2)[3][:2] - runs[i][3][:2]
    src = np.array([*runs[i][3][:2], math.atan2(stride[1], stride[0])])
    dst = np.array([*origin[:2], math.atan2(np.sin(start_feet[:, 2]).sum(),
                                            np.cos(start_feet[:, 2]).sum())])
    place = _rigid(src, dst)
    best = None
    travel = float(np.linalg.norm(goal_feet[:, :2].mean(0) - start_feet[:, :2].mean(0)))
    for n in range(2 if travel > MIN_TWO_STEPS else 1, 13):
        f, _, _, fp = _extended(runs, i + n)
        here = place(fp)
        want = complex(*(goal_feet[f, :2] - origin[:2]))
        have = complex(*(here[:2] - origin[:2]))
        if abs(have) < 1e-6:
            continue
        ratio = want / have
        cost = abs(math.log(max(abs(ratio), 1e-6))) + 0.3 * abs(math.atan2(ratio.imag,
                                                                          ratio.real))
        if best is None or cost < best[0]:
            best = (cost, n, ratio)
    _, n, ratio = best
    turn, scale = math.atan2(ratio.imag, ratio.real), abs(ratio)
    sequence = []
    for j in range(1, n + 1):
        f, _, _, fp = _extended(runs, i + j)
        if j == n:
            sequence.append((f, goal_feet[f].copy()))
            continue
        p = j / n
        here = place(fp)
        z = complex(*(here[:2] - origin[:2])) * (scale ** p) * complex(math.cos(p * turn),
                                                                        math.sin(p * turn))
        sequence.append((f, np.array([origin[0] + z.real, origin[1] + z.imag,
                                      here[2] + p * turn])))
    closing = 1 - sequence[-1][0]
    sequence.append((closing, goal_feet[closing].copy()))
    # Clip events: footfall j lifts at the end of run i + j - 2 and lands at run i + j's start.
    events = []
    for j in range(1, n + 2):
        off = _extended(runs, i + j - 2)[2] if i + j - 2 >= 0 else float(runs[0][2])
        events += [off, _extended(runs, i + j)[1]]
    clip_knots = np.maximum.accumulate(np.asarray(events, float))
    slow = np.ones(len(clip_knots))
    slow[:2] = SLOW_START
    slow[-2:] = SLOW_CLOSE
    gaps = np.maximum(np.diff(clip_knots) / cycle.fps, 1.0 / cycle.fps)
    plan_knots = start_delay + np.concatenate([[0.0], np.cumsum(gaps * slow[1:])])
    lift_offs = [float(t) for t in plan_knots[0::2]]
    landings = [float(t) for t in plan_knots[1::2]]
    return WalkSteps(sequence, lift_offs, landings, plan_knots, clip_knots, cycle, float(scale))


def gait_track(steps: WalkSteps, frames: int, fps: float = 30.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """The clip's anatomical angles (frames, J, 3) and root height (frames,) on the plan's
    frames (piecewise-linear time map through the knots; frames past the clip fold back by
    whole strides)."""
    cycle = steps.cycle
    t = np.arange(frames) / fps
    c = np.interp(t, steps.plan_knots, steps.clip_knots)
    last = cycle.angles.shape[0] - 1
    runs = cycle.runs
    same = [r for r in runs if r[0] == runs[-1][0]]
    period = float(same[-1][1] - same[-2][1]) if len(same) >= 2 else float(last)
    over = c > last
    c[over] -= period * np.ceil((c[over] - last) / period)
    c = np.clip(c, 0, last)
    lo = np.floor(c).astype(int)
    hi = np.minimum(lo + 1, last)
    w = (c - lo)[:, None, None]
    angles = (1 - w) * cycle.angles[lo] + w * cycle.angles[hi]
    root_z = (1 - w[:, 0, 0]) * cycle.root_z[lo] + w[:, 0, 0] * cycle.root_z[hi]
    return angles, root_z
