"""The perceptual study's design: questions, catch trials, anonymous clip ids, rater order.

The study follows GOAL (Taheri et al., CVPR 2022, Sec. 5): each rater watches motion videos and
rates four features on a 1-5 Likert scale; catch trials drop raters who do not pay attention.

Catch trials (the choice, and why): a catch clip is a real motion (a generated or a reference
one, alternately) made *unmistakably* broken by teleporting the body: in every other block of
0.4 s the whole body is shifted 0.5 m sideways (perpendicular to its heading) and 0.3 m up,
then snaps back; the last block is unshifted. The limbs keep moving as in the source motion,
so only a rater who watches the clip can tell it from the others, and no one who watches can
take a body that jumps half a metre and floats for realistic. The expected answer is
**overall realism 1 or 2** (:data:`CATCH_RULE`); a rater who gives 3 or more to any catch clip
is dropped (:mod:`goalgrasp.study.aggregate`). An on-screen instruction ("answer 1 to all") was
considered: it needs text drawn into the video and checks reading rather than watching the
motion, so the broken-motion check was preferred.

Rater order: the page and :func:`rater_order` compute the same order from the rater id and
the study seed (FNV-1a 32-bit hash of ``"SEED:RATER"`` seeding a mulberry32 generator, then
Fisher-Yates shuffles), so an order is stable per rater and different between raters, needs
no server, and can be recomputed here.
"""

from __future__ import annotations

import dataclasses
import math
import random
import re
from collections.abc import Iterator, Sequence

import numpy as np

from goalgrasp.motion import Motion

__all__ = [
    "QUESTIONS",
    "FEATURES",
    "LIKERT",
    "CATCH_RULE",
    "CSV_COLUMNS",
    "RATER_PATTERN",
    "clip_ids",
    "catch_motion",
    "catch_passed",
    "rater_order",
]

#: The four questions: (id, wording). Answers are integers 1-5, see :data:`LIKERT`.
QUESTIONS: tuple[tuple[str, str], ...] = (
    ("overall", "How realistic is the motion overall?"),
    ("foot_contact", "How realistic is the contact of the feet with the ground "
                     "(no sliding, floating or sinking into it)?"),
    ("grasp", "How realistic is the final grasp of the object by the hand "
              "(the hand touches the object and does not go through it)?"),
    ("head", "How realistic is the orientation of the head (does the person look where "
             "a person doing this would look)?"),
)
#: Feature ids in question order (CSV column names).
FEATURES: tuple[str, ...] = tuple(q for q, _ in QUESTIONS)
#: Labels of the Likert scale, answer 1 first.
LIKERT: tuple[str, ...] = ("very unrealistic", "unrealistic", "neither", "realistic",
                           "very realistic")
#: What a rater must answer on a catch clip: ``overall`` at most 2.
CATCH_RULE: dict[str, object] = {
    "kind": "teleport",
    "question": "overall",
    "max": 2,
    "text": "Catch clips show a motion whose body teleports (jumps 0.5 m sideways and 0.3 m up "
            "every other 0.4 s). A rater passes a catch clip by rating overall realism 1 or 2; "
            "a rater failing any catch clip is dropped.",
}
#: Columns of the CSV the page writes, in order.
CSV_COLUMNS: tuple[str, ...] = ("rater", "clip", "trial_index", *FEATURES, "seconds", "study")
#: Rater ids the page accepts (safe in CSV cells and file names).
RATER_PATTERN = r"[A-Za-z0-9_.@-]{1,64}"

_M32 = 0xFFFFFFFF
TELEPORT_SIDE, TELEPORT_UP, TELEPORT_BLOCK_S = 0.5, 0.3, 0.4  # meters, meters, seconds


def clip_ids(n: int, seed: int) -> list[str]:
    """``n`` distinct anonymous clip ids (8 hex digits), deterministic in ``seed``."""
    rng = random.Random(f"goalgrasp-study-ids:{seed}")
    ids: list[str] = []
    while len(ids) < n:
        candidate = f"{rng.getrandbits(32):08x}"
        if candidate not in ids:
            ids.append(candidate)
    return ids


def catch_motion(motion: Motion) -> Motion:
    """``motion`` with its body teleporting (module docstring); the object is unchanged.

    Frames are split into blocks of 0.4 s (at most a third of the motion, at least one frame);
    odd blocks except the last are shifted by 0.5 m along the body's right at the grasp frame
    and 0.3 m up (meters, world z-up). Vertices, joints and translation move together.
    """
    frames = motion.num_frames
    block = max(1, min(round(TELEPORT_BLOCK_S * motion.fps), frames // 3))
    heading = motion.heading(motion.grasp_frame)
    offset = np.array([math.sin(heading) * TELEPORT_SIDE, -math.cos(heading) * TELEPORT_SIDE,
                       TELEPORT_UP], dtype=np.float32)  # the body's right side, and up
    blocks = np.arange(frames) // block
    shifted = (blocks % 2 == 1) & (blocks != blocks[-1])
    if not shifted.any() and frames > 1:  # very short motions: still one visible jump
        shifted[frames // 2] = True
    shift = shifted[:, None].astype(np.float32) * offset
    return dataclasses.replace(
        motion, vertices=motion.vertices + shift[:, None], joints=motion.joints + shift[:, None],
        translation=motion.translation + shift, meta={},
    )


def catch_passed(ratings: dict[str, int], rule: dict[str, object] = CATCH_RULE) -> bool:
    """Whether ``ratings`` (feature id -> 1..5) of a catch clip satisfy ``rule``."""
    return int(ratings[str(rule["question"])]) <= int(rule["max"])


# --- rater order: the page's JavaScript does exactly this --------------------------------------
def _fnv1a(text: str) -> int:
    h = 0x811C9DC5
    for byte in text.encode("utf-8"):
        h = ((h ^ byte) * 0x01000193) & _M32
    return h


def _mulberry32(state: int) -> Iterator[float]:
    """Uniform floats in [0, 1); JavaScript's 32-bit integer maths kept modulo 2^32."""
    while True:
        state = (state + 0x6D2B79F5) & _M32
        t = ((state ^ (state >> 15)) * (state | 1)) & _M32
        t ^= (t + ((t ^ (t >> 7)) * (t | 61))) & _M32
        yield ((t ^ (t >> 14)) & _M32) / 4294967296.0


def _shuffle(items: list[str], rng: Iterator[float]) -> list[str]:
    items = list(items)
    for i in range(len(items) - 1, 0, -1):
        j = math.floor(next(rng) * (i + 1))
        items[i], items[j] = items[j], items[i]
    return items


def rater_order(rater: str, clips: Sequence[str], always: Sequence[str], seed: int,
                per_rater: int | None = None) -> list[str]:
    """The clips rater ``rater`` sees, in order, as the study page computes it.

    Args:
        rater: rater id (matching :data:`RATER_PATTERN`; surrounding spaces are removed).
        clips: the rated (non-catch) clip ids, in the manifest's order.
        always: clip ids every rater sees (the catch clips).
        seed: the study seed.
        per_rater: rated clips per rater (a random subset), or None for all.
    Returns:
        ``per_rater`` (or all) of ``clips`` plus all of ``always``, shuffled.
    """
    rater = rater.strip()
    if not re.fullmatch(RATER_PATTERN, rater):
        raise ValueError(f"rater id {rater!r} must be 1-64 letters, digits or _ . @ -")
    rng = _mulberry32(_fnv1a(f"{int(seed)}:{rater}"))
    chosen = list(clips)
    if per_rater is not None and per_rater < len(chosen):
        chosen = _shuffle(chosen, rng)[:per_rater]
    return _shuffle(chosen + list(always), rng)
