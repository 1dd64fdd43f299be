"""Scripted evaluation scenarios: where the object stands and where the body starts.

Conventions (DESIGN §2): world frame, right-handed, +z up, ground z = 0, meters, radians in
code (the ``*_deg`` fields are degrees, for people reading the results).

Objects (:func:`list_objects`) come from one of:

- ``"builtin"`` (every built-in object) or built-in names, comma-separated (``"mug,bowl"``);
- a folder of mesh files (:data:`~goalgrasp.objects.catalogue.MESH_SUFFIXES`, each file one
  object);
- a GSO-style folder (``index.json`` beside the ``.ply`` meshes, as the corpus reads it; its
  hand-sized objects, by default only the validation split the shipped models never saw);
- a grasp corpus (``CORPUS/grasps/validation/*.npz``): the first validation grasp of each
  object, whose table placement and body shape the scenarios keep (as
  ``benchmarks/eval_generate.py`` does).

A mesh that cannot be read is skipped with a warning (and listed in the results), so one bad
file does not stop an evaluation of hundreds; a source with no readable object is an error.

Scenarios (:func:`make_scenarios`), per object, one per (table height, distance band) pair:

- the object's bottom on a table top at each of :attr:`ScenarioConfig.heights` (there is no
  table mesh: the object stands at that height, as in ``generate``); for corpus objects the
  corpus's own table height and object pose, so the pairs are starts per band;
- the object turned by a yaw uniform in [-pi, pi) (corpus objects: the corpus yaw);
- the body's start on a circle around the object at a distance uniform within the band
  (horizontal, from the object's centre), from a direction uniform around it (corpus objects:
  the side the corpus grasp came from, +-20 deg);
- its heading: facing the object, turned by up to :attr:`ScenarioConfig.narrow_deg` either way,
  except every :attr:`ScenarioConfig.wide_every`-th scenario (``heading_kind = "wide"``),
  turned by :attr:`ScenarioConfig.narrow_deg` to :attr:`ScenarioConfig.wide_deg`.

Every draw comes from a generator seeded by ``(seed, CRC-32 of the object's key, index)``, so
an object's scenarios do not depend on which other objects are evaluated, and the GNet seed of
each scenario is drawn from it too: same seed, same scenarios, same motions.
"""

from __future__ import annotations

import math
import warnings
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from goalgrasp.objects import BUILTIN_OBJECTS, ObjectMesh, builtin_object, is_builtin, load_object
from goalgrasp.objects.catalogue import find_gso_dir, list_folder

__all__ = [
    "EvalObject",
    "Scenario",
    "ScenarioConfig",
    "band_label",
    "list_objects",
    "make_scenarios",
]

#: Half-width of the cone of approach directions around a corpus grasp's own side, degrees.
CORPUS_APPROACH_DEG = 20.0

Split = Literal["auto", "validation", "train", "all"]
Units = Literal["auto", "m", "cm", "mm"]


@dataclass(frozen=True)
class ScenarioConfig:
    """How scenarios are drawn (module docstring)."""

    heights: tuple[float, ...] = (0.6, 0.8, 1.0)
    """Table-top heights the object's bottom stands at, meters."""
    bands: tuple[tuple[float, float], ...] = ((0.5, 1.5), (1.5, 3.0))
    """Start-distance bands (low, high), meters, horizontal from the object's centre."""
    narrow_deg: float = 10.0
    """Largest heading offset from facing the object for ordinary starts, degrees."""
    wide_deg: float = 30.0
    """Largest heading offset for the wide starts, degrees (they start at ``narrow_deg``)."""
    wide_every: int = 3
    """Every this-many-th scenario of an object (index % wide_every == wide_every - 1) is wide;
    0: none."""

    def __post_init__(self) -> None:
        if not self.heights or any(not (0.0 <= h <= 1.5) for h in self.heights):
            raise ValueError(f"heights must be table tops of 0-1.5 m, got {list(self.heights)}.")
        if not self.bands:
            raise ValueError("bands must hold at least one (low, high) start-distance band.")
        for lo, hi in self.bands:
            if not 0.3 <= lo < hi <= 6.0:
                raise ValueError(f"a start-distance band must satisfy 0.3 <= low < high <= 6 m, "
                                 f"got ({lo}, {hi}).")
        if not 0.0 <= self.narrow_deg <= self.wide_deg <= 180.0:
            raise ValueError(f"need 0 <= narrow_deg <= wide_deg <= 180, got {self.narrow_deg} "
                             f"and {self.wide_deg}.")
        if self.wide_every < 0:
            raise ValueError(f"wide_every must be >= 0, got {self.wide_every}.")

    @classmethod
    def from_edges(cls, edges: list[float] | tuple[float, ...], **kwargs: Any) -> ScenarioConfig:
        """Bands from increasing edges: ``(0.5, 1.5, 3)`` -> ``((0.5, 1.5), (1.5, 3))``."""
        e = [float(x) for x in edges]
        if len(e) < 2 or any(b <= a for a, b in zip(e[:-1], e[1:], strict=True)):
            raise ValueError(f"distance edges must be at least two increasing numbers, got {e}.")
        return cls(bands=tuple(zip(e[:-1], e[1:], strict=True)), **kwargs)


@dataclass(eq=False)
class EvalObject:
    """One object to evaluate on.

    Attributes:
        key: stable identifier (``"builtin:mug"``, ``"gso:NAME"``, a file path); seeds its
            scenarios.
        name: short name.
        mesh: the object in its canonical frame.
        placement: for corpus objects, ``{"pose": (4, 4) object-to-world, "shape": (S,) body
            shape, "approach": (2,) unit vector from the object towards the corpus body,
            "file": the grasp file}``; None for free objects.
    """

    key: str
    name: str
    mesh: ObjectMesh
    placement: dict[str, Any] | None = None


@dataclass(frozen=True)
class Scenario:
    """One scripted start (world frame, meters; ``*_deg`` in degrees for reading).

    Attributes:
        id: unique, stable name (``"<object>#<index>"``).
        object_key, object_name: the object (:class:`EvalObject`).
        index: index among the object's scenarios.
        object_position: (3,) its bottom centre, meters (z = table height).
        object_yaw: its rotation about +z, radians.
        table_height_m: z of ``object_position``.
        band: (low, high) start-distance band, meters.
        start_distance_m: horizontal start-to-object-centre distance, meters.
        start_position: (2,) the body's ground position (x, y), meters.
        start_heading: its heading, radians from +x, counter-clockwise.
        heading_offset_deg: signed offset of the heading from facing the object, degrees.
        heading_kind: ``"narrow"`` or ``"wide"``.
        seed: the GNet seed of this scenario.
        shape: (S,) body shape, or None for the backend's average adult.
    """

    id: str
    object_key: str
    object_name: str
    index: int
    object_position: tuple[float, float, float]
    object_yaw: float
    table_height_m: float
    band: tuple[float, float]
    start_distance_m: float
    start_position: tuple[float, float]
    start_heading: float
    heading_offset_deg: float
    heading_kind: str
    seed: int
    shape: tuple[float, ...] | None = field(default=None)

    @property
    def band_label(self) -> str:
        """The band as text, ``"0.5-1.5 m"``."""
        return band_label(self.band)

    def row(self) -> dict[str, Any]:
        """The fields a result row carries (JSON-able; ``scenario`` is the id)."""
        d = asdict(self)
        d["scenario"] = d.pop("id")
        d["band"] = self.band_label
        d["object_yaw_deg"] = math.degrees(d.pop("object_yaw"))
        d["start_heading_deg"] = math.degrees(d.pop("start_heading"))
        d["scenario_distance_m"] = d.pop("start_distance_m")
        d["object"] = d.pop("object_name")
        d.pop("shape")
        d["object_position"] = list(self.object_position)
        d["start_position"] = list(self.start_position)
        return d


def band_label(band: tuple[float, float]) -> str:
    """``(0.5, 1.5)`` -> ``"0.5-1.5 m"``."""
    return f"{band[0]:g}-{band[1]:g} m"


# --- objects ------------------------------------------------------------------------------------
def _load(path: Path, key: str, name: str, units: Units, skipped: list[dict[str, str]]
          ) -> ObjectMesh | None:
    try:
        return load_object(path, units=units, name=name)
    except (ValueError, FileNotFoundError, OSError) as exc:
        warnings.warn(f"skipping object {str(path)!r}: {exc}", stacklevel=3)
        skipped.append({"object": key, "reason": str(exc)})
        return None


def _corpus_grasp_files(folder: Path) -> list[Path] | None:
    """The validation grasp files of a grasp corpus at ``folder``, or None if it is not one."""
    for sub in (folder / "grasps" / "validation", folder / "validation"):
        if sub.is_dir() and any(sub.glob("*.npz")):
            return sorted(sub.glob("*.npz"))
    return None


def _corpus_objects(files: list[Path], max_objects: int | None, gso_dir: str | None,
                    skipped: list[dict[str, str]]) -> list[EvalObject]:
    from goalgrasp.data.sequence import load_sequence, resolve_object

    gso = find_gso_dir(files[0].parent, gso_dir)
    out: list[EvalObject] = []
    seen: set[str] = set()
    for f in files:
        if max_objects is not None and len(out) >= max_objects:
            break
        try:
            seq = load_sequence(f)
        except ValueError as exc:
            warnings.warn(f"skipping {f}: {exc}", stacklevel=2)
            skipped.append({"object": str(f), "reason": str(exc)})
            continue
        if seq.object_source in seen:
            continue
        seen.add(seq.object_source)
        try:
            mesh = resolve_object(seq, gso)
        except (ValueError, FileNotFoundError, OSError) as exc:
            warnings.warn(f"skipping object {seq.object_source!r}: {exc}", stacklevel=2)
            skipped.append({"object": seq.object_source, "reason": str(exc)})
            continue
        g = int(seq.grasp_frame)
        pose = seq.object_pose[g].astype(np.float64)
        back = seq.translation[g, :2].astype(np.float64) - pose[:2, 3]
        norm = float(np.linalg.norm(back))
        approach = back / norm if norm > 1e-6 else np.array([-1.0, 0.0])
        out.append(EvalObject(seq.object_source, seq.object_name, mesh, {
            "pose": pose, "shape": seq.shape.astype(np.float64), "approach": approach,
            "file": str(f)}))
    return out


def list_objects(spec: str, max_objects: int | None = None, split: Split = "auto",
                 gso_dir: str | None = None, units: Units = "auto"
                 ) -> tuple[list[EvalObject], list[dict[str, str]]]:
    """The objects named by ``spec`` (module docstring), sorted, at most ``max_objects``.

    Args:
        spec: ``"builtin"``, built-in names (comma-separated), a mesh folder, a GSO folder
            or a grasp corpus folder.
        max_objects: keep the first this many readable objects (None: all).
        split: ``"auto"`` (GSO folder: its validation split; otherwise all), ``"validation"``,
            ``"train"`` or ``"all"`` (the corpus's split rule, ``goalgrasp.synth.scenes``;
            a grasp corpus is always its validation split).
        gso_dir: the GSO folder a grasp corpus's ``gso:`` objects live in (default: found
            beside the corpus, as :func:`~goalgrasp.objects.catalogue.find_gso_dir` looks).
        units: length unit of the files of a mesh folder (``goalgrasp.objects.load_object``:
            "auto" takes meters and refuses sizes that look like cm or mm).
    Returns:
        the objects, and the skipped ones (``{"object", "reason"}``).
    Raises:
        ValueError: an unknown name, a folder without meshes, or no readable object.
    """
    from goalgrasp.synth.scenes import object_split

    if max_objects is not None and max_objects < 1:
        raise ValueError(f"max_objects must be at least 1, got {max_objects}.")
    if split not in ("auto", "validation", "train", "all"):
        raise ValueError(f"split must be auto, validation, train or all, got {split!r}.")
    skipped: list[dict[str, str]] = []
    folder = Path(spec)
    entries: list[tuple[str, str, Path | None]] = []  # (key, name, path or None for built-ins)
    if folder.is_dir():
        corpus = _corpus_grasp_files(folder)
        if corpus is not None:
            objects = _corpus_objects(corpus, max_objects, gso_dir, skipped)
            if not objects:
                raise ValueError(f"no readable object among the validation grasps in {folder}")
            return objects, skipped
        gso = (folder / "index.json").is_file()
        entries = [(e.source, e.name, e.path) for e in list_folder(
            folder, hint="pass a folder of meshes, a GSO folder, a grasp corpus or 'builtin'")]
        wanted = ("validation" if gso else "all") if split == "auto" else split
    elif "/" in spec or spec.startswith("."):
        raise ValueError(f"--objects {spec!r}: no such folder; pass a folder of meshes, a GSO "
                         "folder, a grasp corpus, 'builtin' or built-in names")
    else:
        names = list(BUILTIN_OBJECTS) if spec == "builtin" else [
            s.strip() for s in spec.split(",") if s.strip()]
        unknown = [n for n in names if not is_builtin(n)]
        if unknown or not names:
            bad = ", ".join(unknown) or "(empty)"
            raise ValueError(f"--objects {spec!r}: not a folder, and {bad} not built-in; "
                             f"built-ins: {', '.join(BUILTIN_OBJECTS)}")
        entries = [(f"builtin:{n}", n, None) for n in names]
        wanted = "all" if split == "auto" else split
    if wanted != "all":
        entries = [e for e in entries if object_split(e[0], e[1]) == wanted]
    objects: list[EvalObject] = []
    for key, name, path in entries:
        if max_objects is not None and len(objects) >= max_objects:
            break
        mesh = builtin_object(name) if path is None else _load(path, key, name, units, skipped)
        if mesh is not None:
            objects.append(EvalObject(key, name, mesh))
    if not objects:
        raise ValueError(f"no readable {'' if wanted == 'all' else wanted + ' '}object in "
                         f"{spec!r} ({len(skipped)} skipped)")
    return objects, skipped


# --- scenarios ----------------------------------------------------------------------------------
def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _object_scenarios(obj: EvalObject, seed: int, cfg: ScenarioConfig) -> list[Scenario]:
    pairs = [(h, b) for h in cfg.heights for b in cfg.bands]
    key = zlib.crc32(obj.key.encode("utf-8"))
    out = []
    for k, (height, band) in enumerate(pairs):
        rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, key, k])
        if obj.placement is None:
            yaw = float(rng.uniform(-math.pi, math.pi))
            position = (0.0, 0.0, float(height))
            approach = float(rng.uniform(-math.pi, math.pi))
            shape = None
        else:
            pose = obj.placement["pose"]
            yaw = math.atan2(pose[1, 0], pose[0, 0])
            position = tuple(float(x) for x in pose[:3, 3])
            a = obj.placement["approach"]
            approach = math.atan2(a[1], a[0]) + math.radians(
                rng.uniform(-CORPUS_APPROACH_DEG, CORPUS_APPROACH_DEG))
            shape = tuple(float(x) for x in obj.placement["shape"])
        distance = float(rng.uniform(*band))
        wide = cfg.wide_every > 0 and k % cfg.wide_every == cfg.wide_every - 1
        if wide:
            offset = float(rng.uniform(cfg.narrow_deg, cfg.wide_deg)) * (
                1.0 if rng.random() < 0.5 else -1.0)
        else:
            offset = float(rng.uniform(-cfg.narrow_deg, cfg.narrow_deg))
        # The start is ``distance`` from the object's centre along ``approach``; facing the
        # object is the opposite direction.
        start = (position[0] + distance * math.cos(approach),
                 position[1] + distance * math.sin(approach))
        heading = _wrap(approach + math.pi + math.radians(offset))
        out.append(Scenario(
            id=f"{obj.name}#{k}", object_key=obj.key, object_name=obj.name, index=k,
            object_position=position, object_yaw=_wrap(yaw), table_height_m=float(position[2]),
            band=(float(band[0]), float(band[1])), start_distance_m=distance,
            start_position=start, start_heading=heading, heading_offset_deg=offset,
            heading_kind="wide" if wide else "narrow", seed=int(rng.integers(2**31)),
            shape=shape))
    return out


def make_scenarios(objects: list[EvalObject], seed: int = 0,
                   config: ScenarioConfig | None = None) -> list[Scenario]:
    """The scenarios of every object (module docstring), in object order.

    Args:
        objects: from :func:`list_objects`.
        seed: the evaluation's seed.
        config: heights, bands and headings (default :class:`ScenarioConfig`).
    Returns:
        ``len(objects) * len(heights) * len(bands)`` scenarios with unique ids.
    """
    cfg = config or ScenarioConfig()
    scenarios = [s for obj in objects for s in _object_scenarios(obj, seed, cfg)]
    ids = [s.id for s in scenarios]
    if len(set(ids)) != len(ids):
        # Two objects with the same short name (e.g. mug.obj and mug.ply): key the ids by key.
        scenarios = [Scenario(**{**asdict(s), "id": f"{s.object_key}#{s.index}",
                                 "band": s.band}) for s in scenarios]
    return scenarios
