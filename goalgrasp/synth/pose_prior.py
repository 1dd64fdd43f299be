"""A pose prior for whole-body solves: a Gaussian mixture over the posture joints' rotations.

The prior scores how likely a body pose's *posture* is under retargeted motion capture (CMU
walks, reaches and bends on Anny; ``benchmarks/fit_pose_prior.py`` builds the shipped file).
Posture joints (:data:`POSTURE_ROLES`): the spine, both clavicles, the free (left) shoulder and
elbow, both hips and knees. Not in it: the neck and head (they turn to look at the object, which
the mocap seldom does; the solves keep the head level with their own term), the grasping right
arm's shoulder, elbow and wrist, the fingers, and the root's yaw (the heading is free); the
root's tilt enters relative to its heading (:func:`root_tilt`).

Features (:func:`posture_features`): per posture joint its local rotation in the 6D form
(:func:`goalgrasp.rotations.rotmat_to_6d`), then the root's tilt in the same form: ``D = 6 *
(n + 1)`` numbers. The mixture has ``K`` components with full covariances (a floor
``variance_floor`` added to their diagonals), fitted by weighted EM (:func:`fit_gmm`, torch,
float64, seeded k-means++ start).

:meth:`PosePrior.nll` gives the negative log-likelihood per pose (nats, differentiable in the
rotations): lower is more like the mocap. Files (:meth:`PosePrior.save`, :meth:`PosePrior.load`)
are small ``.npz`` with a schema string :data:`SCHEMA`; the shipped one is
:data:`DEFAULT_PRIOR_PATH`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from goalgrasp._npz import write_npz_atomic
from goalgrasp.body.base import BodyModel
from goalgrasp.rotations import rotmat_to_6d

__all__ = ["SCHEMA", "POSTURE_ROLES", "DEFAULT_PRIOR_PATH", "PosePrior", "posture_joints",
           "root_tilt", "posture_features", "fit_gmm", "fit_pose_prior", "load_default_prior"]

SCHEMA = "goalgrasp.pose_prior/1"
#: (role, side) of the posture joints, in feature order (side None: centre line).
POSTURE_ROLES: tuple[tuple[str, str | None], ...] = (
    ("spine", None),
    ("clavicle", "left"), ("clavicle", "right"), ("shoulder", "left"), ("elbow", "left"),
    ("hip", "left"), ("hip", "right"), ("knee", "left"), ("knee", "right"),
)
#: The shipped prior (Anny), rebuilt by ``benchmarks/fit_pose_prior.py``.
DEFAULT_PRIOR_PATH = Path(__file__).resolve().parents[1] / "weights" / "pose_prior_anny.npz"


def posture_joints(body: BodyModel) -> torch.Tensor:
    """(n,) LongTensor: the body's posture joints (:data:`POSTURE_ROLES`), in feature order."""
    roles = body.roles
    return torch.cat([roles.ids(role, side) if side else roles.ids(role)
                      for role, side in POSTURE_ROLES])


def root_tilt(root: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) the root's world rotation with its heading (yaw about +z) removed.

    The heading is that of the body's lateral axis (local +x, the body's left): the tilt is
    ``Rz(-yaw) @ root`` with ``yaw = atan2(l_y, l_x)``, ``l = root[..., :, 0]``.
    """
    lat = root[..., :, 0]
    yaw = torch.atan2(lat[..., 1], lat[..., 0])
    c, s = torch.cos(yaw), torch.sin(yaw)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    unyaw = torch.stack([torch.stack([c, s, zero], -1), torch.stack([-s, c, zero], -1),
                         torch.stack([zero, zero, one], -1)], -2)
    return unyaw @ root


def posture_features(rotations: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """(B, 6 * (n + 1)) features of poses: the n posture joints' 6D rotations, then the root's
    tilt's.

    Args:
        rotations: (B, J, 3, 3) local joint rotations (``rotations[:, 0]`` the root's world one).
        joints: (n,) posture joint indices (:func:`posture_joints`).
    """
    if rotations.dim() != 4 or rotations.shape[-2:] != (3, 3):
        raise ValueError(f"rotations must have shape (B, J, 3, 3), got "
                         f"{tuple(rotations.shape)}; pass a batch of poses.")
    local = rotmat_to_6d(rotations[:, joints.to(rotations.device)])
    tilt = rotmat_to_6d(root_tilt(rotations[:, 0]))
    return torch.cat([local.flatten(1), tilt], dim=1)


def _log_gauss(x: torch.Tensor, means: torch.Tensor, chol: torch.Tensor) -> torch.Tensor:
    """(N, K) log densities of x (N, D) under K Gaussians (means (K, D), Cholesky factors of
    the covariances (K, D, D))."""
    d = x.shape[-1]
    diff = (x[None] - means[:, None]).transpose(1, 2)  # (K, D, N)
    z = torch.linalg.solve_triangular(chol, diff, upper=False)  # (K, D, N)
    maha = z.square().sum(1).T  # (N, K)
    log_det = 2 * torch.log(torch.diagonal(chol, dim1=-2, dim2=-1)).sum(-1)  # (K,)
    return -0.5 * (maha + log_det[None] + d * math.log(2 * math.pi))


def fit_gmm(x: torch.Tensor, components: int, sample_weight: torch.Tensor | None = None,
            iterations: int = 200, variance_floor: float = 1e-3, tolerance: float = 1e-6,
            seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Weighted EM for a full-covariance Gaussian mixture (float64).

    Args:
        x: (N, D) samples.
        components: K >= 1 (at most N).
        sample_weight: (N,) non-negative weights (default: all 1).
        iterations: most EM steps; stops once the weighted mean log-likelihood gains less than
            ``tolerance``.
        variance_floor: added to each covariance's diagonal.
        seed: the k-means++ start's generator seed.
    Returns:
        ``(weights (K,), means (K, D), covariances (K, D, D))``, float64.
    """
    x = torch.as_tensor(x, dtype=torch.float64)
    n = x.shape[0]
    if x.dim() != 2 or not 1 <= components <= n:
        raise ValueError(f"fit_gmm needs x (N, D) with N >= components >= 1, got "
                         f"{tuple(x.shape)} and {components} components.")
    w = (torch.ones(n, dtype=torch.float64) if sample_weight is None
         else torch.as_tensor(sample_weight, dtype=torch.float64))
    if w.shape != (n,) or bool((w < 0).any()) or not float(w.sum()) > 0:
        raise ValueError(f"sample_weight must be (N,) = ({n},) non-negative with a positive "
                         f"sum, got shape {tuple(w.shape)}.")
    w = w / w.sum()
    gen = torch.Generator().manual_seed(seed)
    # k-means++ start: each next centre drawn with probability ~ weight * squared distance.
    centres = [int(torch.multinomial(w, 1, generator=gen))]
    for _ in range(1, components):
        d2 = torch.cdist(x, x[centres]).square().min(1).values
        centres.append(int(torch.multinomial(w * d2 + 1e-300, 1, generator=gen)))
    means = x[centres].clone()
    eye = torch.eye(x.shape[1], dtype=torch.float64)
    centred = x - (w[:, None] * x).sum(0)
    cov = ((w[:, None] * centred).T @ centred + variance_floor * eye).expand(
        components, -1, -1).clone()
    mix = torch.full((components,), 1.0 / components, dtype=torch.float64)
    previous = -math.inf
    for _ in range(iterations):
        log_p = _log_gauss(x, means, torch.linalg.cholesky(cov)) + mix.log()[None]
        total = torch.logsumexp(log_p, dim=1)
        resp = (log_p - total[:, None]).exp() * w[:, None]  # (N, K), weighted
        mass = resp.sum(0).clamp(min=1e-12)
        mix = mass / mass.sum()
        means = (resp.T @ x) / mass[:, None]
        diff = x[None] - means[:, None]  # (K, N, D)
        cov = torch.einsum("kn,kni,knj->kij", resp.T, diff, diff) / mass[:, None, None]
        cov = cov + variance_floor * eye
        score = float((w * total).sum())
        if score - previous < tolerance:
            break
        previous = score
    return mix, means, cov


@dataclass
class PosePrior:
    """A Gaussian mixture over posture features (module docstring).

    Attributes:
        weights: (K,) mixture weights.
        means: (K, D) component means.
        scale_tril: (K, D, D) Cholesky factors of the component covariances.
        joint_names: the posture joints' names (the body's), in feature order.
        joints: (n,) their indices in the body's joint order.
        meta: what it was fitted from (JSON-able).
    """

    weights: torch.Tensor
    means: torch.Tensor
    scale_tril: torch.Tensor
    joint_names: tuple[str, ...]
    joints: torch.Tensor
    meta: dict

    @property
    def dim(self) -> int:
        """D, the feature size."""
        return int(self.means.shape[1])

    def check_body(self, body: BodyModel) -> None:
        """Raise ValueError unless ``body`` has this prior's posture joints at its indices."""
        names = tuple(body.roles.joint_names[i] for i in posture_joints(body))
        if names != self.joint_names:
            raise ValueError(f"pose prior made for joints {self.joint_names[:3]}..., the body "
                             f"{body.name!r} has {names[:3]}...; fit a prior for this body.")

    def nll_features(self, features: torch.Tensor) -> torch.Tensor:
        """(B,) negative log-likelihood (nats) of features (B, D), differentiable."""
        dtype, device = features.dtype, features.device
        log_p = _log_gauss(features, self.means.to(device, dtype),
                           self.scale_tril.to(device, dtype))
        return -torch.logsumexp(log_p + self.weights.to(device, dtype).log()[None], dim=1)

    def nll(self, rotations: torch.Tensor) -> torch.Tensor:
        """(B,) negative log-likelihood (nats) of poses (B, J, 3, 3), differentiable."""
        return self.nll_features(posture_features(rotations, self.joints))

    def save(self, path: str | Path) -> None:
        """Write the prior as a small ``.npz`` (float32 members, schema :data:`SCHEMA`)."""
        import json

        write_npz_atomic(Path(path), {
            "schema": np.array(SCHEMA), "weights": self.weights.float().numpy(),
            "means": self.means.float().numpy(), "scale_tril": self.scale_tril.float().numpy(),
            "joint_names": np.array(self.joint_names), "joints": self.joints.numpy(),
            "meta": np.array(json.dumps(self.meta, sort_keys=True))})

    @classmethod
    def load(cls, path: str | Path) -> PosePrior:
        """Read a file written by :meth:`save`; ValueError for another schema."""
        import json

        path = Path(path)
        if not path.is_file():
            raise ValueError(f"no pose prior file at {path}; rebuild it with "
                             f"benchmarks/fit_pose_prior.py.")
        with np.load(path, allow_pickle=False) as z:
            schema = str(z["schema"]) if "schema" in z.files else "none"
            if schema != SCHEMA:
                raise ValueError(f"pose prior {path.name} has schema {schema!r}, expected "
                                 f"{SCHEMA!r}; rebuild it with benchmarks/fit_pose_prior.py.")
            return cls(weights=torch.from_numpy(z["weights"].astype(np.float64)),
                       means=torch.from_numpy(z["means"].astype(np.float64)),
                       scale_tril=torch.from_numpy(z["scale_tril"].astype(np.float64)),
                       joint_names=tuple(str(n) for n in z["joint_names"]),
                       joints=torch.from_numpy(z["joints"].astype(np.int64)),
                       meta=json.loads(str(z["meta"])))


def fit_pose_prior(body: BodyModel, rotations: torch.Tensor, components: int = 4,
                   sample_weight: torch.Tensor | None = None, variance_floor: float = 1e-3,
                   iterations: int = 200, seed: int = 0, meta: dict | None = None) -> PosePrior:
    """Fit a :class:`PosePrior` to poses of ``body``.

    Args:
        body: the body model the poses are for (its roles give the posture joints).
        rotations: (N, J, 3, 3) poses (e.g. retargeted mocap frames).
        components, sample_weight, variance_floor, iterations, seed: as :func:`fit_gmm`.
        meta: stored with the prior (what it was fitted from).
    """
    joints = posture_joints(body)
    x = posture_features(torch.as_tensor(rotations, dtype=torch.float64), joints)
    mix, means, cov = fit_gmm(x, components, sample_weight, iterations=iterations,
                              variance_floor=variance_floor, seed=seed)
    names = tuple(body.roles.joint_names[i] for i in joints)
    return PosePrior(weights=mix, means=means, scale_tril=torch.linalg.cholesky(cov),
                     joint_names=names, joints=joints, meta=dict(meta or {}))


_LOADED: dict[tuple[str, float], PosePrior] = {}


def load_default_prior(body: BodyModel) -> PosePrior:
    """The shipped prior (:data:`DEFAULT_PRIOR_PATH`), checked against ``body``'s joints (read
    once per file version: solvers may call this every step)."""
    key = (str(DEFAULT_PRIOR_PATH), DEFAULT_PRIOR_PATH.stat().st_mtime
           if DEFAULT_PRIOR_PATH.is_file() else 0.0)
    if key not in _LOADED:
        _LOADED[key] = PosePrior.load(DEFAULT_PRIOR_PATH)
    prior = _LOADED[key]
    prior.check_body(body)
    return prior
