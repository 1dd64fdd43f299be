"""Data: the sequence file format every source writes and every training set reads (DESIGN §8).

Conventions (DESIGN §2): right-handed world, +z up, ground z = 0, meters, 30 fps.
"""

from goalgrasp.data.sequence import (
    BODY_MODELS,
    SCHEMA_VERSION,
    SPLITS,
    Sequence,
    load_sequence,
    resolve_object,
    save_sequence,
)

__all__ = [
    "BODY_MODELS",
    "SCHEMA_VERSION",
    "SPLITS",
    "Sequence",
    "load_sequence",
    "resolve_object",
    "save_sequence",
]
