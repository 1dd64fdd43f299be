"""Helpers every motion-capture reader shares: file checks, numbers, Euler angles, roles, and
turning parsed positions into a :class:`~goalgrasp.data.mocap.clip.MocapClip` (meters, z-up,
ground at z = 0)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from goalgrasp.data.mocap.clip import (
    FOOT_ROLES,
    ROLE_ALIASES,
    ROLE_NAMES,
    Y_UP_TO_Z_UP,
    MocapClip,
    MocapFormatError,
    ground_offset,
)

__all__ = ["check_file", "euler", "find_roles", "finish_clip", "floats"]


def check_file(path: str | Path, what: str) -> Path:
    """``path`` as a Path; FileNotFoundError naming ``what`` when it is not a file."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{what} file not found: {p}; check the path.")
    return p


def euler(order: str, angles: np.ndarray) -> np.ndarray:
    """(T, k) angles in radians about the axes ``order`` (k letters; lower case = extrinsic,
    upper case = intrinsic, as scipy) -> (T, 3, 3)."""
    if not order:
        return np.broadcast_to(np.eye(3), (angles.shape[0], 3, 3)).copy()
    return Rotation.from_euler(order, np.ascontiguousarray(angles).reshape(-1, len(order))
                               ).as_matrix()


def find_roles(names: tuple[str, ...], roles: Mapping[str, str] | None) -> dict[str, int]:
    """Role -> point index: the pelvis is point 0, others by :data:`ROLE_ALIASES` (the first
    present wins), then the explicit ``roles`` overrides (role -> joint name)."""
    lower = {n.lower(): i for i, n in reversed(list(enumerate(names)))}
    found: dict[str, int] = {"pelvis": 0}
    for role, aliases in ROLE_ALIASES.items():
        for alias in aliases:
            if alias in lower:
                found[role] = lower[alias]
                break
    for role, name in (roles or {}).items():
        if role not in ROLE_NAMES:
            raise ValueError(f"unknown role {role!r}; roles are {ROLE_NAMES}.")
        if name not in names:
            raise ValueError(f"role {role!r} names joint {name!r}, which is not in the clip; "
                             f"joints are {list(names)}.")
        found[role] = names.index(name)
    return found


def finish_clip(names: list[str], parents: list[int], positions: np.ndarray, fps: float,
                scale: float, up: str, roles: Mapping[str, str] | None, source: str) -> MocapClip:
    """The clip of parsed (T, J, 3) ``positions`` in file units: scaled to meters, turned z-up
    when ``up`` is ``"y"``, roles found, and shifted so the ground is at z = 0."""
    if up not in ("y", "z"):
        raise ValueError(f"up must be 'y' or 'z', got {up!r}.")
    pos = positions * scale
    if up == "y":
        pos = pos @ Y_UP_TO_Z_UP.T
    names_t = tuple(names)
    found = find_roles(names_t, roles)
    feet = [found[r] for r in FOOT_ROLES if r in found]
    pos[..., 2] -= ground_offset(pos, fps, feet, found["pelvis"])
    return MocapClip(fps, names_t, np.asarray(parents, dtype=np.int64), pos, found, source)


def floats(tokens: list[str], where: str) -> np.ndarray:
    """(k,) float64 of ``tokens``; MocapFormatError naming ``where`` (file:line) otherwise."""
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        raise MocapFormatError(f"{where}: expected numbers, got {' '.join(tokens)!r}.") from None

