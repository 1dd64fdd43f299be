"""Range-of-motion tables for :mod:`goalgrasp.body.limits`, one row per joint, degrees.

Each row is ``name: (family, target, flexion, abduction, twist)``:

* ``family`` picks the anatomical-frame and neutral-pose rule (see :mod:`goalgrasp.body.limits`).
* ``target`` is where the joint's twist axis (its bone) points in the reference pose: another
  joint's name, ``"child"`` (the first child), ``"bone"`` (anny's own bone axis, head to tail),
  ``"parent"`` (the parent-to-joint direction, for leaf bones), or ``"forward"``.
* ``flexion``, ``abduction``, ``twist``: (min, max) in degrees from the *anatomical neutral*
  (standing straight, arms hanging with the thumbs forward, fingers straight), with anatomical
  signs that hold on both sides of the body:

  - flexion > 0: anatomical flexion (trunk/neck/head forward, hip forward, knee heel-back,
    ankle dorsiflexion, toes toward the sole, shoulder forward, elbow hand-toward-shoulder,
    wrist and fingers toward the palm, thumb across the palm, clavicle protraction, eyes and
    jaw down);
  - abduction > 0: away from the midline (limbs), radial deviation (wrist, index and middle
    fingers), ulnar (ring and little fingers), palmar abduction (thumb), elevation (clavicle),
    to the left (trunk, neck, head, jaw), toe-out (ankle, toes);
  - twist > 0: internal rotation / pronation (limbs, hands), inversion (foot), to the left
    (trunk, neck, head), posterior rotation (clavicle).

Sources (values as tabulated in them; where a rig splits one anatomical joint over several
bones the range is divided between them, as each row says):

* AAOS = American Academy of Orthopaedic Surgeons, *Joint Motion: Method of Measuring and
  Recording* (1965).
* N&W = Norkin & White, *Measurement of Joint Motion: A Guide to Goniometry* (3rd ed., 2003).
* Hume = Hume et al., "Functional range of motion of the joints of the hand", J. Hand Surg.
  15A (1990) 240-243 (active finger flexion).
* Kapandji = Kapandji, *The Physiology of the Joints*, vols 1-3 (regional spine ranges, thumb,
  sternoclavicular joint).
* Inman = Inman, Saunders & Abbott, "Observations on the function of the shoulder joint",
  J. Bone Joint Surg. 26 (1944): scapulohumeral rhythm (2:1 glenohumeral : scapulothoracic).
* Leigh & Zee, *The Neurology of Eye Movements* (oculomotor range); El-Shennawy et al.,
  "Kinematics of the carpometacarpal joints", J. Hand Surg. 26A (2001) (finger CMC mobility).
* "ours" marks a value chosen here (small rig bones, soft tissue, no clinical norm).
"""

from __future__ import annotations

__all__ = ["ANNY_TABLE", "SMPLX_TABLE", "FAMILIES", "mirror_table"]

Row = tuple[str, str, tuple[float, float], tuple[float, float], tuple[float, float]]

# --- frame and neutral rules per family (see goalgrasp.body.limits) ------------------------
#: family: (neutral rule, flexion direction m, abduction direction, twist "from", twist "to").
#: Neutral rules: "none" (the reference is neutral), "hang" (upper arm straight down),
#: "straighten" (bone along the parent segment), "beside_index" (thumb metacarpal along the
#: wrist-to-index-knuckle line). Directions are world axes of the neutral pose ("lateral",
#: "medial" per side) or the hand's ("palmar", "radial", "ulnar"); "bend" is the plane the
#: reference forearm is bent in (when bent over 10 deg), else anterior. Positive twist turns
#: "from" towards "to".
FAMILIES: dict[str, tuple[str, str, str, str, str]] = {
    "rigid": ("none", "anterior", "up", "anterior", "up"),
    "spine": ("none", "anterior", "left", "anterior", "left"),
    "eye": ("none", "down", "lateral", "up", "medial"),
    "jaw": ("none", "down", "left", "up", "left"),
    "hip": ("none", "anterior", "lateral", "anterior", "medial"),
    "knee": ("none", "posterior", "lateral", "anterior", "medial"),
    "ankle": ("none", "up", "lateral", "down", "medial"),
    "toes": ("none", "down", "lateral", "down", "medial"),
    "clavicle": ("none", "anterior", "up", "anterior", "up"),
    "shoulder": ("hang", "anterior", "lateral", "anterior", "medial"),
    "arm_twist": ("none", "anterior", "lateral", "anterior", "medial"),
    "elbow": ("straighten", "bend", "lateral", "anterior", "medial"),
    "wrist": ("straighten", "palmar", "radial", "anterior", "medial"),
    "metacarpal": ("none", "palmar", "radial", "anterior", "medial"),
    "finger": ("straighten", "palmar", "radial", "anterior", "medial"),
    "finger_ulnar": ("straighten", "palmar", "ulnar", "anterior", "medial"),
    "thumb_cmc": ("beside_index", "ulnar", "palmar", "anterior", "medial"),
    "thumb": ("straighten", "ulnar", "palmar", "anterior", "medial"),
}

FREE = (float("-inf"), float("inf"))
RIGID = (-5.0, 5.0)  # ours: bones that are rigid in anatomy, a little slack for the rig

# --- shared anatomical ranges (full joint, before any split) ---------------------------------
# AAOS: hip flexion 120, extension 30, abduction 45, adduction 30, int./ext. rotation 45/45.
HIP = ((-30.0, 120.0), (-30.0, 45.0), (-45.0, 45.0))
# AAOS: knee flexion 135 (hyperextension to 10 noted); varus/valgus laxity is a few degrees,
# +-8 here (ours: also absorbs flexion about an axis a few degrees off ours); tibial rotation
# int. 20 / ext. 30 (N&W, knee flexed).
KNEE = ((-10.0, 135.0), (-8.0, 8.0), (-30.0, 20.0))
# AAOS: ankle dorsiflexion 20, plantarflexion 50; inversion 35, eversion 15 (foot);
# N&W: forefoot abduction 10, adduction 20.
ANKLE = ((-50.0, 20.0), (-20.0, 10.0), (-15.0, 35.0))
# AAOS: great-toe MTP flexion 45, extension 70 (all toes as one joint in SMPL-X).
TOES = ((-70.0, 45.0), (-10.0, 10.0), (-5.0, 5.0))
# AAOS / Inman: shoulder flexion 180, extension 60, abduction 180, int. 70 / ext. 90 rotation;
# 2:1 rhythm: glenohumeral ~120 of the 180 elevation, scapula ~60. Adduction across the body
# (horizontal adduction, N&W) needs negative abduction: -45.
GLENOHUMERAL = ((-60.0, 120.0), (-45.0, 120.0), (-90.0, 70.0))
# Kapandji vol. 1 / Inman / N&W: sternoclavicular elevation up to ~45, depression ~5-10,
# protraction and retraction ~15-30, posterior axial rotation ~30-50. With the glenohumeral
# 120, full elevation reaches ~165 of AAOS's 180 (the rest comes from the trunk).
SHOULDER_GIRDLE = ((-20.0, 20.0), (-10.0, 45.0), (-30.0, 30.0))
# AAOS: elbow flexion 150 (hyperextension to 10 noted); carrying-angle play ~ +-10 (ours).
ELBOW = ((-10.0, 150.0), (-10.0, 10.0))
# AAOS: forearm pronation 80, supination 80.
FOREARM_TWIST = (-80.0, 80.0)
# AAOS: wrist flexion 80, extension 70, radial deviation 20, ulnar deviation 30.
WRIST = ((-70.0, 80.0), (-30.0, 20.0))
# Fingers, AAOS: MCP flexion 90 (hyperextension up to 45 passive: we keep 30, active), PIP 100,
# DIP 90 (hyperextension 10); Hume: active MCP 100, PIP 105, DIP 85 (the larger is kept);
# N&W: MCP abduction ~20 from the metacarpal line; with the fingers together the ulnar fingers
# sit ~15-20 past that line because the metacarpals fan (SMPL-X's flat hand: little finger
# -21), so +-25 (ours). PIP/DIP side play and all axial play: ours (+-10: a rig's flexion
# axes are not exactly ours, and the fingers' anatomical flexion axes converge).
MCP = ((-30.0, 100.0), (-25.0, 25.0), (-10.0, 10.0))
PIP = ((-5.0, 105.0), (-10.0, 10.0), (-10.0, 10.0))
DIP = ((-10.0, 90.0), (-10.0, 10.0), (-10.0, 10.0))
# Thumb, AAOS: CMC flexion 15, extension 20, (palmar) abduction 70; Kapandji: opposition adds
# flexion (to ~45) and ~30-45 axial pronation of the first metacarpal; MCP flexion 50 (Hume:
# 56), IP flexion 80 (Hume: 73), IP hyperextension ~20. Our CMC zero lays the thumb along the
# index metacarpal; both rigs' resting thumbs already sit ~35 deg radially abducted
# ("extension") from it, so the extension bound is widened to 50 (ours, a guess).
THUMB_CMC = ((-50.0, 50.0), (-10.0, 75.0), (-20.0, 45.0))
THUMB_MCP = ((-10.0, 60.0), (-20.0, 20.0), (-15.0, 15.0))
THUMB_IP = ((-20.0, 85.0), (-10.0, 10.0), (-10.0, 10.0))
# Eyes (Leigh & Zee, The Neurology of Eye Movements: oculomotor range ~ +-45 horizontal,
# ~ 30 up / 45 down; torsion small).
EYE = ((-30.0, 45.0), (-45.0, 45.0), (-5.0, 5.0))
# Jaw: maximal mouth opening ~ 40-50 mm is ~ 25-30 deg of mandible rotation; lateral excursion
# ~ 10 mm (clinical TMJ norms; converted to degrees: ours).
JAW = ((-3.0, 30.0), (-8.0, 8.0), (-5.0, 5.0))


def _split(rng: tuple[float, float], parts: int) -> tuple[float, float]:
    return (rng[0] / parts, rng[1] / parts)


# Spine. Kapandji vol. 3: lumbar flexion 60, extension 35, lateral flexion 20, axial rotation 5;
# thoracic flexion 45, extension 25, lateral flexion 20, rotation 35 (each side). AAOS cervical:
# flexion 45, extension 45, lateral bending 45, rotation 60.
LUMBAR = ((-35.0, 60.0), (-20.0, 20.0), (-5.0, 5.0))
THORACIC = ((-25.0, 45.0), (-20.0, 20.0), (-35.0, 35.0))
CERVICAL = ((-45.0, 45.0), (-45.0, 45.0), (-60.0, 60.0))


def _split_all(rng, parts: int) -> tuple[tuple[float, float], ...]:
    return tuple(_split(r, parts) for r in rng)


# --- Anny (rig "anny-notoes", 76 bones): centre line and left side; .R rows mirror .L -------
ANNY_TABLE_HALF: dict[str, Row] = {
    "root": ("root", "bone", FREE, FREE, FREE),  # world orientation: not limited
    # Lumbar spine over spine05, spine04, spine03 (a third each); thoracic over spine02,
    # spine01 (half each). Kapandji vol. 3.
    "spine05": ("spine", "bone", *_split_all(LUMBAR, 3)),
    "spine04": ("spine", "bone", *_split_all(LUMBAR, 3)),
    "spine03": ("spine", "bone", *_split_all(LUMBAR, 3)),
    "spine02": ("spine", "bone", *_split_all(THORACIC, 2)),
    "spine01": ("spine", "bone", *_split_all(THORACIC, 2)),
    # Cervical range (AAOS) over neck01, neck02, neck03 and head (a quarter each).
    "neck01": ("spine", "bone", *_split_all(CERVICAL, 4)),
    "neck02": ("spine", "bone", *_split_all(CERVICAL, 4)),
    "neck03": ("spine", "bone", *_split_all(CERVICAL, 4)),
    "head": ("spine", "bone", *_split_all(CERVICAL, 4)),
    "eye.L": ("eye", "bone", *EYE),  # Leigh & Zee
    # Pelvis halves: rigid in anatomy (ours).
    "pelvis.L": ("rigid", "bone", RIGID, RIGID, RIGID),
    # Hip (AAOS) at upperleg01; its rotation split half-half with the thigh twist bone.
    "upperleg01.L": ("hip", "lowerleg01.L", HIP[0], HIP[1], _split(HIP[2], 2)),
    "upperleg02.L": ("hip", "bone", RIGID, RIGID, _split(HIP[2], 2)),
    # Knee (AAOS, N&W) at lowerleg01; tibial rotation split with the shin twist bone.
    "lowerleg01.L": ("knee", "foot.L", KNEE[0], KNEE[1], _split(KNEE[2], 2)),
    "lowerleg02.L": ("knee", "bone", RIGID, RIGID, _split(KNEE[2], 2)),
    "foot.L": ("ankle", "bone", *ANKLE),  # AAOS, N&W (ankle + subtalar + forefoot)
    # Shoulder girdle (Kapandji, Inman) split over clavicle (sternoclavicular) and shoulder01
    # (acromioclavicular / scapula), half each.
    "clavicle.L": ("clavicle", "bone", *_split_all(SHOULDER_GIRDLE, 2)),
    "shoulder01.L": ("clavicle", "bone", *_split_all(SHOULDER_GIRDLE, 2)),
    # Glenohumeral (AAOS, Inman) at upperarm01; humeral rotation half-half with upperarm02.
    "upperarm01.L": ("shoulder", "lowerarm01.L", GLENOHUMERAL[0], GLENOHUMERAL[1],
                     _split(GLENOHUMERAL[2], 2)),
    "upperarm02.L": ("arm_twist", "bone", RIGID, RIGID, _split(GLENOHUMERAL[2], 2)),
    # Elbow (AAOS) at lowerarm01; pronation/supination (AAOS) half-half with lowerarm02.
    "lowerarm01.L": ("elbow", "wrist.L", ELBOW[0], ELBOW[1], _split(FOREARM_TWIST, 2)),
    "lowerarm02.L": ("arm_twist", "bone", RIGID, RIGID, _split(FOREARM_TWIST, 2)),
    # Wrist (AAOS); the radiocarpal joint has no axial rotation: +-15 for soft tissue (ours).
    "wrist.L": ("wrist", "finger3-1.L", WRIST[0], WRIST[1], (-15.0, 15.0)),
    # Carpometacarpal joints of the fingers (ours, after El-Shennawy et al. 2001: index and
    # middle nearly immobile, ring ~10, little ~15-20 flexion).
    "metacarpal1.L": ("metacarpal", "bone", RIGID, RIGID, RIGID),
    "metacarpal2.L": ("metacarpal", "bone", RIGID, RIGID, RIGID),
    "metacarpal3.L": ("metacarpal", "bone", (-5.0, 10.0), RIGID, RIGID),
    "metacarpal4.L": ("metacarpal", "bone", (-5.0, 20.0), RIGID, (-10.0, 10.0)),
    # Thumb: finger1-1 = CMC, finger1-2 = MCP, finger1-3 = IP (AAOS, Kapandji, Hume).
    "finger1-1.L": ("thumb_cmc", "bone", *THUMB_CMC),
    "finger1-2.L": ("thumb", "bone", *THUMB_MCP),
    "finger1-3.L": ("thumb", "bone", *THUMB_IP),
}
for _f, _fam in ((2, "finger"), (3, "finger"), (4, "finger_ulnar"), (5, "finger_ulnar")):
    for _s, _rng in ((1, MCP), (2, PIP), (3, DIP)):  # AAOS, Hume, N&W (see MCP/PIP/DIP)
        ANNY_TABLE_HALF[f"finger{_f}-{_s}.L"] = (_fam, "bone", *_rng)

# --- SMPL-X (55 joints): centre line and left side; right_ rows mirror left_ ----------------
SMPLX_TABLE_HALF: dict[str, Row] = {
    "pelvis": ("root", "child", FREE, FREE, FREE),  # world orientation: not limited
    "spine1": ("spine", "child", *LUMBAR),  # Kapandji: lumbar
    "spine2": ("spine", "child", *_split_all(THORACIC, 2)),  # thoracic, half each
    "spine3": ("spine", "neck", *_split_all(THORACIC, 2)),
    "neck": ("spine", "child", *_split_all(CERVICAL, 2)),  # AAOS cervical, half each
    "head": ("spine", "parent", *_split_all(CERVICAL, 2)),
    "jaw": ("jaw", "forward", *JAW),
    "left_eye_smplhf": ("eye", "forward", *EYE),
    "left_hip": ("hip", "child", *HIP),  # AAOS
    "left_knee": ("knee", "child", *KNEE),  # AAOS, N&W
    "left_ankle": ("ankle", "child", *ANKLE),  # AAOS, N&W
    "left_foot": ("toes", "forward", *TOES),  # AAOS (great toe)
    "left_collar": ("clavicle", "child", *SHOULDER_GIRDLE),  # Kapandji, Inman
    "left_shoulder": ("shoulder", "child", *GLENOHUMERAL),  # AAOS, Inman
    # Elbow (AAOS) with the whole forearm rotation: SMPL-X has no forearm twist bone.
    "left_elbow": ("elbow", "child", *ELBOW, FOREARM_TWIST),
    # Wrist (AAOS); fitted SMPL-X poses (GRAB, AMASS) put part of the forearm rotation into
    # the wrist's twist, so half the pronation range is allowed here as well (ours).
    "left_wrist": ("wrist", "left_middle1", *WRIST, _split(FOREARM_TWIST, 2)),
    # Thumb: thumb1 = CMC, thumb2 = MCP, thumb3 = IP (AAOS, Kapandji, Hume).
    "left_thumb1": ("thumb_cmc", "child", *THUMB_CMC),
    "left_thumb2": ("thumb", "child", *THUMB_MCP),
    "left_thumb3": ("thumb", "parent", *THUMB_IP),
}
for _f, _fam in (("index", "finger"), ("middle", "finger"), ("ring", "finger_ulnar"),
                 ("pinky", "finger_ulnar")):
    for _s, _rng in ((1, MCP), (2, PIP), (3, DIP)):  # AAOS, Hume, N&W
        SMPLX_TABLE_HALF[f"left_{_f}{_s}"] = (_fam, "child" if _s < 3 else "parent", *_rng)


def mirror_table(half: dict[str, Row], left: str, right: str) -> dict[str, Row]:
    """Full table from centre-line and left rows: each name containing ``left`` gets a twin
    with ``right`` (targets renamed too); the signs of the angles are anatomical, so the
    numbers are the same on both sides."""
    full = dict(half)
    for name, (family, target, *ranges) in half.items():
        if left in name:
            full[name.replace(left, right)] = (family, target.replace(left, right), *ranges)
    return full


ANNY_TABLE = mirror_table(ANNY_TABLE_HALF, ".L", ".R")
SMPLX_TABLE = mirror_table(SMPLX_TABLE_HALF, "left_", "right_")
