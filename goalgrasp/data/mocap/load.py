"""Reading a motion-capture clip by its file suffix (``.amc`` with its ``.asf``, ``.bvh``)."""

from __future__ import annotations

import re
from pathlib import Path

from goalgrasp.data.mocap._parse import check_file
from goalgrasp.data.mocap.asf_amc import read_asf_amc
from goalgrasp.data.mocap.bvh import read_bvh
from goalgrasp.data.mocap.clip import MocapClip

__all__ = ["load_mocap"]


def _guess_asf(amc: Path) -> Path:
    subject = re.split(r"[_\-]", amc.stem, maxsplit=1)[0]
    candidate = amc.with_name(f"{subject}.asf")
    if candidate.is_file():
        return candidate
    others = sorted(amc.parent.glob("*.asf"))
    if len(others) == 1:
        return others[0]
    raise FileNotFoundError(f"no ASF skeleton found for {amc} (looked for {candidate.name} and "
                            f"a single .asf in its folder); pass asf=PATH.")


def load_mocap(path: str | Path, asf: str | Path | None = None, **kwargs) -> MocapClip:
    """Read a clip by its suffix: ``.amc`` (with ``asf``, or ``<subject>.asf`` beside it, e.g.
    ``02.asf`` for ``02_01.amc``) or ``.bvh``. ``kwargs`` go to the reader."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".amc":
        check_file(p, "AMC")
        return read_asf_amc(asf if asf is not None else _guess_asf(p), p, **kwargs)
    if suffix == ".bvh":
        return read_bvh(p, **kwargs)
    raise ValueError(f"cannot read motion capture {p}: suffix {p.suffix!r}; supported: .amc "
                     f"(with its .asf), .bvh.")
