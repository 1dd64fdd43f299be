"""The plan of a walking approach and reach: footsteps, timing, pelvis path, hand path.

Everything here is kinematic bookkeeping in plain numpy at 30 fps; the whole-body solve
(:mod:`goalgrasp.synth.motion_solve`) turns the plan into joint rotations. Figures are taken
from the gait and reaching literature:

* **Step length** about 0.41 x stature and **cadence** 100-120 steps/min at a comfortable speed
  (Grieve & Gear 1966; Perry, *Gait Analysis*, 1992); each step's swing takes about 80 % of
  the step time (double support ~20 % of it); the first step from standing and the last two
  (deceleration, then a closing step) are slower.
* **Swing foot**: rises on a smooth arch (peak sole lift a few cm, never under a few mm) while
  it travels on a smoothstep path over the middle 80 % of the swing (peak speed 1.9x its mean;
  rising and landing in place: no slip at the ground); stance feet stay
  exactly where they landed (no sliding by construction).
* **Pelvis**: through the midpoint of the feet at each footfall, lowest there and highest at
  mid-stance (vertical range a few cm), over the goal pose's pelvis shortly after the last
  footfall (its height settling until the grasp).
* **Reach** (Jeannerod 1984; Marteniuk et al. 1990): the wrist travels on a bell-shaped speed
  profile peaking at about 40 % of the movement, overlapping the last steps; the hand opens
  to its peak aperture at about 65 % of the reach, then closes onto the grasp.
* **Gaze** turns to the object early and keeps it in view.

Frames: world, z-up, meters; yaw about +z, 0 = facing +x. A footprint is (x, y, yaw) of a
foot's sole centre and heading.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.special import betainc

__all__ = ["PlanConfig", "MotionPlan", "plan_motion", "reach_profile", "minimum_jerk"]

FPS = 30.0


@dataclass
class PlanConfig:
    """Gait and reach figures of the plan (ranges are sampled per sequence)."""

    step_ratio: tuple[float, float] = (0.40, 0.46)   #: step length / stature
    cadence: tuple[float, float] = (105.0, 122.0)    #: steps per minute
    swing_share: float = 0.8                         #: swing time / step time
    start_delay: tuple[float, float] = (0.25, 0.5)   #: standing still before the first step, s
    settle: tuple[float, float] = (0.25, 0.4)        #: last footfall -> grasp, s
    arrive: float = 0.3                              #: last footfall -> pelvis on the goal, s
    reach_time: tuple[float, float] = (0.9, 1.2)     #: reach duration, s (plus 0.25 s per m)
    lift: float = 0.06                               #: peak sole lift at a full step, m
    clearance: float = 0.004                         #: a swinging sole is never lower, m
    pivot: float = 0.1                               #: swing share at each end without travel
    bob: float = 0.008                               #: pelvis vertical half-range at a full step
    # 0.55 in the world frame: the body's own deceleration moves the peak measured relative
    # to the pelvis earlier, into the human 0.3-0.4 (docs/corpus.md; 0.4 made the corpus
    # the shipped MNet learned from).
    reach_peak: float = 0.55                         #: wrist peak speed, share of the reach
    aperture_peak: float = 0.65                      #: peak hand opening, share of the reach
    look_start: tuple[float, float] = (0.05, 0.3)    #: the head starts turning, s
    look_time: float = 0.5                           #: ... and is on the object after this, s
    still_tolerance: tuple[float, float] = (0.02, 0.14)  #: a foot needs no step within (m, rad)


def minimum_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile 10u^3 - 15u^4 + 6u^5 on [0, 1] (clipped outside)."""
    u = np.clip(u, 0.0, 1.0)
    return u ** 3 * (10 - 15 * u + 6 * u ** 2)


def reach_profile(u: np.ndarray, peak: float = 0.4) -> np.ndarray:
    """Bell-shaped reach position profile on [0, 1] whose speed peaks at ``peak``.

    A regularised incomplete beta function (speed = a beta density with mode ``peak``).
    """
    a = 1.0 + 4.0 * peak                 # mode (a-1)/(a+b-2) = peak with a + b = 6
    b = 6.0 - a
    return betainc(a, b, np.clip(u, 0.0, 1.0))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


@dataclass
class MotionPlan:
    """A planned motion of ``frames`` frames at 30 fps, the last one the grasp.

    Attributes (T = frames; feet indexed 0 = left, 1 = right):
        foot_xy: (2, T, 2) sole-centre position of each foot, m.
        foot_yaw: (2, T) foot heading, rad.
        foot_lift: (2, T) sole lift above its footprint, m (0 in stance).
        foot_from, foot_to: (2, T) index of the footprint a foot leaves / reaches (equal in
            stance); footprint 0 is the start, ``footprint_count[f] - 1`` the goal.
        swing: (2, T) swing progress in [0, 1] while the foot swings, -1 in stance.
        root_xy: (T, 2), root_z: (T,), root_yaw: (T,) pelvis path (root joint), m / rad.
        walk: (T,) gait envelope in [0, 1] (arm swing, leg pattern).
        reach: (T,) reach progress in [0, 1] (0 before the reach starts).
        body_blend: (T,) how far the upper body has gone from walking to the goal pose.
        leg_blend: (T,) same for the legs.
        aperture: (T,) hand opening in [0, 1] (1 = fully open).
        finger_blend: (T,) fingers' share of the goal grasp.
        look: (T,) weight of the look-at term.
        ref_blend: (2, T) each foot's sole shape, 0 = the start pose's, 1 = the goal pose's.
        footfalls: list of (frame, foot) of each footfall.
        reach_start: frame the reach starts.
        step_length, cadence: the sampled gait figures (m, steps/min).
        gait: optional (T, J, 3) anatomical joint angles of a real walk on the plan's frames
            (the solve's prior for the legs and the arm swing); ``None``: the hand-made pattern.
        source: the real walk's clip id, or "".
    """

    frames: int
    foot_xy: np.ndarray
    foot_yaw: np.ndarray
    foot_lift: np.ndarray
    foot_from: np.ndarray
    foot_to: np.ndarray
    swing: np.ndarray
    root_xy: np.ndarray
    root_z: np.ndarray
    root_yaw: np.ndarray
    walk: np.ndarray
    reach: np.ndarray
    body_blend: np.ndarray
    leg_blend: np.ndarray
    aperture: np.ndarray
    finger_blend: np.ndarray
    look: np.ndarray
    ref_blend: np.ndarray
    footfalls: list[tuple[int, int]] = field(default_factory=list)
    footprint_count: tuple[int, int] = (1, 1)
    reach_start: int = 0
    step_length: float = 0.0
    cadence: float = 0.0
    gait: np.ndarray | None = None
    source: str = ""

    @property
    def stance(self) -> np.ndarray:
        """(2, T) bool: the foot is planted."""
        return self.swing < 0


def _path(c0: np.ndarray, h0: float, c1: np.ndarray, h1: float, n: int = 200):
    """A cubic Hermite curve from c0 (heading h0) to c1 (heading h1): points (n, 2),
    cumulative arc length (n,)."""
    dist = float(np.linalg.norm(c1 - c0))
    t0 = dist * np.array([np.cos(h0), np.sin(h0)])
    t1 = dist * np.array([np.cos(h1), np.sin(h1)])
    u = np.linspace(0, 1, n)[:, None]
    pts = ((2 * u ** 3 - 3 * u ** 2 + 1) * c0 + (u ** 3 - 2 * u ** 2 + u) * t0
           + (-2 * u ** 3 + 3 * u ** 2) * c1 + (u ** 3 - u ** 2) * t1)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return pts, arc


def plan_motion(
    start_feet: np.ndarray,
    goal_feet: np.ndarray,
    start_root: np.ndarray,
    goal_root: np.ndarray,
    start_yaw: float,
    goal_yaw: float,
    stature: float,
    hand_travel: float,
    rng: np.random.Generator,
    config: PlanConfig | None = None,
    steps=None,
) -> MotionPlan:
    """Plan the approach from a standing start to a goal stance and grasp.

    Args:
        start_feet, goal_feet: (2, 3) footprints (x, y, yaw) of the left and right foot.
        start_root, goal_root: (3,) root joint positions, m.
        start_yaw, goal_yaw: body headings, rad.
        stature: body height, m (scales the step length).
        hand_travel: distance the wrist travels during the reach, m (lengthens it).
        rng: random generator (gait figures, first foot, timing jitter).
        steps: optional footsteps from a real walk
            (:class:`goalgrasp.synth.mocap_walks.WalkSteps`): its footprints and timing
            replace the hand-made ones (the pelvis, reach and gaze are planned as without).
    Returns:
        :class:`MotionPlan`.
    """
    cfg = config or PlanConfig()
    walk = steps
    step_nominal = rng.uniform(*cfg.step_ratio) * stature
    cadence = rng.uniform(*cfg.cadence)
    step_time = 60.0 / cadence

    c0 = start_feet[:, :2].mean(0)
    c1 = goal_feet[:, :2].mean(0)
    travel = c1 - c0
    dist = float(np.linalg.norm(travel))
    heading = float(np.arctan2(travel[1], travel[0])) if dist > 1e-6 else start_yaw
    # Walk forwards along a curve leaving along the start heading and arriving along the
    # goal heading; for short moves (a shuffle) the curve is nearly straight.
    bend = min(1.0, dist / 1.0)
    h0 = heading + bend * _wrap(start_yaw - heading)
    h1 = heading + bend * _wrap(goal_yaw - heading)
    pts, arc = _path(c0, h0, c1, h1)
    length = float(arc[-1])

    # Footprints per foot (left 0, right 1), ordered by footfall.
    moved = [np.linalg.norm(goal_feet[f, :2] - start_feet[f, :2]) > cfg.still_tolerance[0]
             or abs(_wrap(goal_feet[f, 2] - start_feet[f, 2])) > cfg.still_tolerance[1]
             for f in (0, 1)]
    steps = int(np.ceil(length / step_nominal - 0.15)) if length > 0.12 else 0
    sequence: list[tuple[int, np.ndarray]] = []       # (foot, footprint)
    if steps == 0:
        # A shuffle: each foot that must move steps once onto its goal footprint.
        first = int(rng.integers(2))
        sequence = [(f, goal_feet[f]) for f in (first, 1 - first) if moved[f]]
    else:
        step = length / steps
        first = int(rng.integers(2))
        width = np.linalg.norm(goal_feet[0, :2] - goal_feet[1, :2]) / 2
        for k in range(1, steps + 2):
            foot = first if k % 2 else 1 - first
            if k >= steps:
                sequence.append((foot, goal_feet[foot]))   # the last step and the closing one
                continue
            s = k * step
            i = min(int(np.searchsorted(arc, s)), len(pts) - 1)
            d = pts[min(i + 1, len(pts) - 1)] - pts[max(i - 1, 0)]
            yaw = float(np.arctan2(d[1], d[0]))
            side = 1.0 if foot == 0 else -1.0          # left foot on the left of the path
            normal = np.array([-np.sin(yaw), np.cos(yaw)])
            xy = pts[i] + side * width * normal
            sequence.append((foot, np.array([xy[0], xy[1], yaw])))
    step_len = length / steps if steps else 0.0
    if walk is not None:
        sequence = walk.sequence
        step_len = float(np.mean([np.linalg.norm(b[1][:2] - a[1][:2]) for a, b in
                                  zip(sequence[:-1], sequence[1:], strict=True)])) if len(
            sequence) > 1 else 0.0

    # Timing: footfall k lands at times[k]; its swing takes swing_share of its step time.
    t = rng.uniform(*cfg.start_delay)
    lift_offs, landings = [], []
    for k, _ in enumerate(sequence):
        short = 0.75 + 0.25 * min(1.0, step_len / step_nominal) if step_len else 0.8
        slow = 1.15 if k == 0 else 1.0
        slow *= 1.1 if k == len(sequence) - 2 else 1.0
        slow *= 1.2 if k == len(sequence) - 1 and len(sequence) > 1 else 1.0
        duration = step_time * short * slow
        if k == 0:
            lift_offs.append(t)
            t += duration * cfg.swing_share
        else:
            lift_offs.append(t + duration * (1 - cfg.swing_share))
            t += duration
        landings.append(t)
    if walk is not None:
        lift_offs, landings = list(walk.lift_offs), list(walk.landings)
        t = landings[-1]
    last_footfall = landings[-1] if landings else t
    reach_time = rng.uniform(*cfg.reach_time) + 0.25 * hand_travel
    end = max(last_footfall + rng.uniform(*cfg.settle), t + 0.5, reach_time + 0.3)
    frames = int(np.ceil(end * FPS)) + 1
    time = np.arange(frames) / FPS
    end = time[-1]
    reach_start_t = end - reach_time

    # Feet: each foot's footprints and swings.
    foot_xy = np.zeros((2, frames, 2))
    foot_yaw = np.zeros((2, frames))
    lift = np.zeros((2, frames))
    swing = -np.ones((2, frames))
    f_from = np.zeros((2, frames), dtype=np.int64)
    f_to = np.zeros((2, frames), dtype=np.int64)
    counts = [1, 1]
    for f in (0, 1):
        foot_xy[f] = start_feet[f, :2]
        foot_yaw[f] = start_feet[f, 2]
    footfalls = []
    for (foot, target), t_off, t_on in zip(sequence, lift_offs, landings, strict=True):
        prev_xy, prev_yaw = foot_xy[foot, -1].copy(), foot_yaw[foot, -1]
        during = (time >= t_off) & (time < t_on)
        u = (time[during] - t_off) / (t_on - t_off)
        # The foot rises (pivoting on its toes) before it travels and lands (on its heel) after:
        # a smoothstep over the middle of the swing (peak speed 1.5 / (1 - 2 pivot) x its mean),
        # no horizontal slip at the ground.
        m = np.clip((u - cfg.pivot) / (1 - 2 * cfg.pivot), 0, 1)
        m = (m * m * (3 - 2 * m))[:, None]
        foot_xy[foot, during] = (1 - m) * prev_xy + m * target[:2]
        foot_yaw[foot, during] = prev_yaw + m[:, 0] * _wrap(target[2] - prev_yaw)
        dist_f = float(np.linalg.norm(target[:2] - prev_xy))
        lift[foot, during] = cfg.clearance + cfg.lift * min(1.0, 0.3 + dist_f / (
            2 * step_nominal)) * np.sin(np.pi * u) ** 0.7  # lifts off and lands steeply
        swing[foot, during] = u
        f_from[foot, during] = counts[foot] - 1
        f_to[foot, during] = counts[foot]
        after = time >= t_on
        foot_xy[foot, after] = target[:2]
        foot_yaw[foot, after] = prev_yaw + _wrap(target[2] - prev_yaw)
        f_from[foot, after] = f_to[foot, after] = counts[foot]
        counts[foot] += 1
        footfalls.append((int(round(t_on * FPS)), foot))

    # Pelvis: through the feet's midpoint at each footfall, settling on the goal root.
    key_t, key_xy, key_yaw = [0.0, lift_offs[0] if lift_offs else 0.0], [start_root[:2]] * 2, [
        start_yaw, start_yaw]
    for t_on in landings[:-1]:
        i = min(int(round(t_on * FPS)), frames - 1)
        mid = foot_xy[:, i].mean(0)
        yaw_here = float(np.angle(np.exp(1j * foot_yaw[:, i]).sum()))
        key_t.append(t_on)
        key_xy.append(mid)
        key_yaw.append(yaw_here)
    # The pelvis is over the goal stance shortly after the last footfall (the walk stops
    # there; the reach may go on) and stays.
    arrive = min(end, (landings[-1] if landings else 0.0) + cfg.arrive)
    for t_key in (arrive, end):
        key_t.append(t_key)
        key_xy.append(goal_root[:2])
        key_yaw.append(goal_yaw)
    key_t = np.asarray(key_t)
    keep = np.concatenate([[True], np.diff(key_t) > 1e-3])
    key_t, key_xy = key_t[keep], np.asarray(key_xy)[keep]
    key_yaw = np.unwrap(np.asarray(key_yaw)[keep])
    root_xy = PchipInterpolator(key_t, key_xy, axis=0)(time)
    root_yaw = PchipInterpolator(key_t, key_yaw)(time)

    # Vertical: lowest at footfalls, highest between; the base height blends to the goal's.
    walking = np.zeros(frames)
    if landings:
        w_on = minimum_jerk((time - lift_offs[0]) / 0.4)
        w_off = 1 - minimum_jerk((time - last_footfall + 0.2) / 0.4)
        walking = w_on * w_off
    bob = np.zeros(frames)
    for t_a, t_b in zip(landings[:-1], landings[1:], strict=True):
        inside = (time >= t_a) & (time < t_b)
        bob[inside] = -0.5 * (1 + np.cos(2 * np.pi * (time[inside] - t_a) / (t_b - t_a)))
    scale = min(1.0, step_len / step_nominal) if step_len else 0.0
    leg_blend = minimum_jerk((time - (last_footfall - 0.25)) / max(end - last_footfall + 0.25,
                                                                   1e-3))
    root_z = ((1 - leg_blend) * start_root[2] + leg_blend * goal_root[2]
              + cfg.bob * scale * walking * (2 * bob + 1))
    # Each foot's sole shape: the start pose's until it first lifts, then the goal pose's; a
    # foot that never steps drifts onto its goal footprint while the legs settle (< 2 cm).
    ref_blend = np.where(f_to > 0, 1.0, 0.0)
    first_swing = (f_from == 0) & (f_to == 1)
    ref_blend[first_swing] = swing[first_swing]
    for f in (0, 1):
        if counts[f] == 1:
            ref_blend[f] = leg_blend
            foot_xy[f] = ((1 - leg_blend)[:, None] * start_feet[f, :2]
                          + leg_blend[:, None] * goal_feet[f, :2])
            foot_yaw[f] = start_feet[f, 2] + leg_blend * _wrap(goal_feet[f, 2]
                                                               - start_feet[f, 2])

    reach_u = (time - reach_start_t) / reach_time
    reach = reach_profile(reach_u, cfg.reach_peak)
    body_blend = minimum_jerk(reach_u)
    # Aperture: opens to its peak at aperture_peak of the reach, then closes on the grasp.
    p = cfg.aperture_peak
    aperture = np.where(reach_u < p, np.sin(0.5 * np.pi * np.clip(reach_u / p, 0, 1)) ** 2,
                        np.cos(0.5 * np.pi * np.clip((reach_u - p) / (1 - p), 0, 1)) ** 2)
    aperture[reach_u <= 0] = 0.0
    finger_blend = minimum_jerk((reach_u - p) / (1 - p))
    look_t0 = rng.uniform(*cfg.look_start)
    look = minimum_jerk((time - look_t0) / cfg.look_time)

    return MotionPlan(
        frames=frames, foot_xy=foot_xy, foot_yaw=foot_yaw, foot_lift=lift, foot_from=f_from,
        foot_to=f_to, swing=swing, root_xy=root_xy, root_z=root_z, root_yaw=root_yaw,
        walk=walking, reach=reach, body_blend=body_blend, leg_blend=leg_blend,
        aperture=aperture, finger_blend=finger_blend, look=look, ref_blend=ref_blend,
        footfalls=footfalls,
        footprint_count=(counts[0], counts[1]),
        reach_start=int(np.clip(np.ceil(reach_start_t * FPS), 0, frames - 1)),
        step_length=step_len, cadence=cadence)
