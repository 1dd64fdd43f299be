"""What every network's training does around the generic :class:`~goalgrasp.train.loop.Trainer`:
the distributed context, the body model, the feature shards (built or brought up to date on the
main process while the others wait) and the checkpoint metadata.

A network's training config (``GNetTrainConfig``, ``MNetTrainConfig``) has the fields
``train`` (:class:`~goalgrasp.train.loop.TrainConfig`), ``loss``, ``features`` (a config with
``to_dict()``), ``body_model`` and ``device``.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalgrasp.body import BodyModel, create_body
from goalgrasp.train.distributed import DistributedContext, barrier, setup_distributed

__all__ = ["PathLike", "PreparedRun", "checkpoint_meta", "prepare_run"]

#: A file or folder path.
PathLike = str | os.PathLike[str]


@dataclass
class PreparedRun:
    """A training run's context, output folder, body model and feature folder."""

    ctx: DistributedContext
    out: Path
    body: BodyModel
    features: Path


def prepare_run(config: Any, data_dir: PathLike, out_dir: PathLike,
                build_features: Callable[..., Any], *, features_dir: PathLike | None = None,
                gso_dir: PathLike | None = None, body: BodyModel | None = None,
                ctx: DistributedContext | None = None) -> PreparedRun:
    """The context, body and feature shards of a training run.

    Args:
        config: the network's training config (module docstring).
        data_dir: folder of sequence files (searched recursively).
        out_dir: output: ``checkpoints/{latest,best}.pt``, ``logs/``, ``history.json`` and,
            unless ``features_dir`` is given, ``features/``.
        build_features: ``build_features(data_dir, features, body, config.features,
            gso_dir=..., progress=...)`` builds or updates the shards (main process only;
            the others wait).
        features_dir: where the shards live (reused and brought up to date).
        gso_dir: GSO object folder for ``gso:`` objects.
        body: the body model (default: ``create_body(config.body_model)``).
        ctx: distributed context (default: :func:`setup_distributed` for ``config.device``,
            from the environment).
    Raises:
        ValueError: ``body`` is not the backend ``config.body_model`` names.
    """
    ctx = ctx or setup_distributed(config.device)
    out = Path(out_dir)
    body = body or create_body(config.body_model)
    if body.name != config.body_model:
        raise ValueError(f"body is {body.name!r} but config.body_model is "
                         f"{config.body_model!r}; make them agree.")
    feats = Path(features_dir) if features_dir is not None else out / "features"
    if ctx.is_main:
        build_features(data_dir, feats, body, config.features, gso_dir=gso_dir,
                       progress=config.train.progress)
    barrier(ctx)
    return PreparedRun(ctx=ctx, out=out, body=body, features=feats)


def checkpoint_meta(kind: str, model_config: dict[str, Any], body: BodyModel, bps: Any,
                    config: Any, frame: str) -> dict[str, Any]:
    """The :class:`~goalgrasp.train.checkpoint.Checkpoint` fields a network fixes: its kind,
    model config, body (name, regions, rig), the BPS basis (``bps``: ``to_tensor()`` and
    ``radius``), and in ``extra`` the feature and loss settings and the input ``frame``."""
    return {"kind": kind, "model_config": model_config, "body_model": body.name,
            "regions": body.regions.to_dict(), "bps_points": bps.to_tensor(),
            "bps_radius": float(bps.radius),
            "extra": {"features": config.features.to_dict(),
                      "loss": dataclasses.asdict(config.loss),
                      "frame": frame, "rig": getattr(body, "rig", None)}}
