"""Settings dataclasses that round-trip through plain dicts (checkpoints, feature indexes)."""

from __future__ import annotations

import dataclasses
from typing import Any, Self

__all__ = ["DictConfig"]


class DictConfig:
    """Mixin for a dataclass of settings: :meth:`to_dict` and a strict :meth:`from_dict`."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Self:
        """Rebuild from :meth:`to_dict`; unknown keys raise ValueError naming them."""
        known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} fields {unknown}; known: "
                             f"{sorted(known)}.")
        return cls(**data)
