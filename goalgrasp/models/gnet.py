"""GNet: the conditional VAE that generates a static whole-body goal grasp (DESIGN §7).

Frame: everything GNet reads and writes is in the *approach frame* of
:func:`goalgrasp.features.approach_frame` (z-up, meters; the object centre at x = y = 0 with
its height kept; the horizontal direction from the body towards the object is +x).

Encoder input (training only): 6D pose of all joints (J x 6), root translation (3), shape (S),
object translation (3: the object's centre), offsets from the ~400 body-sample vertices to the
nearest object points (400 x 3), those vertices (400 x 3), and the object's BPS (K = 1024).
Latent size 16. Decoder input: z, shape, object translation and BPS. Decoder output: 6D pose
of all joints, root translation (3), head direction (3, unit), and offsets from the ~99
right-hand vertices to the object (99 x 3), meters.

Layout (sizes in :class:`GNetConfig`): each of the encoder and the decoder is a BatchNorm of
its (conditioning) input, then ``blocks`` residual blocks of ``width`` units
(:class:`~goalgrasp.models.blocks.ResBlock`); every block after the first also reads the
network's input (GOAL's concatenation) when ``concat_input``; then a Linear head (encoder:
mean and softplus standard deviation of a diagonal Gaussian).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from goalgrasp._checks import check_shape
from goalgrasp._config import DictConfig
from goalgrasp.models.blocks import ResBlock
from goalgrasp.rotations import rot6d_to_rotmat, rotmat_to_6d

__all__ = ["GNetConfig", "GNetOutput", "GNet"]


@dataclass
class GNetConfig(DictConfig):
    """Every size of GNet (saved with each checkpoint).

    The defaults (about 4.4 M parameters, a 17.6 MB float32 file) suit CPU training on a
    few thousand grasps of the Anny backend.
    """

    num_joints: int = 76
    """J, joints of the body backend (Anny ``anny-notoes``: 76)."""
    shape_dim: int = 6
    """S, shape parameters of the backend (Anny: 6 phenotypes)."""
    n_body_vertices: int = 400
    """Body-sample vertices (``VertexRegions.body_sample``)."""
    n_hand_vertices: int = 99
    """Right-hand vertices whose offsets the decoder predicts (``right_hand_sample``)."""
    n_bps: int = 1024
    """BPS basis points of the object feature."""
    latent_dim: int = 16
    """Size of z."""
    width: int = 256
    """Units of every residual block."""
    enc_blocks: int = 2
    """Residual blocks of the encoder."""
    dec_blocks: int = 2
    """Residual blocks of the decoder."""
    dropout: float = 0.3
    """Dropout after each residual block (training only)."""
    concat_input: bool = True
    """Blocks after the first also read the network's input."""

    @property
    def encoder_in(self) -> int:
        return (self.num_joints * 6 + 3 + self.shape_dim + 3 + 2 * 3 * self.n_body_vertices
                + self.n_bps)

    @property
    def condition_dim(self) -> int:
        return self.shape_dim + 3 + self.n_bps

    @property
    def decoder_out(self) -> int:
        return self.num_joints * 6 + 3 + 3 + 3 * self.n_hand_vertices


@dataclass
class GNetOutput:
    """A decoded grasp in the approach frame (meters).

    Attributes:
        rotations: (B, J, 3, 3) joint rotations (root: its orientation in the frame).
        pose6d: (B, J, 6) the same in the 6D form, as decoded (not orthonormalised).
        translation: (B, 3) root joint position.
        head_direction: (B, 3) unit head direction.
        hand_offsets: (B, H, 3) offsets from the right-hand sample vertices to the object.
        mean, std: (B, L) the encoder's Gaussian (None when decoded from the prior).
        z: (B, L) the latent code decoded.
    """

    rotations: torch.Tensor
    pose6d: torch.Tensor
    translation: torch.Tensor
    head_direction: torch.Tensor
    hand_offsets: torch.Tensor
    z: torch.Tensor
    mean: torch.Tensor | None = None
    std: torch.Tensor | None = None


class _Stack(nn.Module):
    """BatchNorm of the input, residual blocks, each after the first reading the input too."""

    def __init__(self, in_dim: int, width: int, blocks: int, dropout: float, concat: bool,
                 passthrough: int = 0) -> None:
        super().__init__()
        if blocks < 1:
            raise ValueError(f"a GNet encoder/decoder needs >= 1 residual block, got {blocks}.")
        self.passthrough = passthrough
        self.norm = nn.BatchNorm1d(in_dim)
        full = in_dim + passthrough
        self.concat = concat
        self.blocks = nn.ModuleList(
            [ResBlock(full, width, dropout=dropout)]
            + [ResBlock(width, width, extra_features=full if concat else 0, dropout=dropout)
               for _ in range(blocks - 1)]
        )

    def forward(self, x: torch.Tensor, passthrough: torch.Tensor | None = None) -> torch.Tensor:
        x = self.norm(x)
        if passthrough is not None:
            x = torch.cat([passthrough, x], dim=1)
        h = self.blocks[0](x)
        for block in self.blocks[1:]:
            h = block(h, x if self.concat else None)
        return h


class GNet(nn.Module):
    """The GNet cVAE (module docstring). Build with a :class:`GNetConfig`."""

    def __init__(self, config: GNetConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or GNetConfig()
        self.encoder = _Stack(cfg.encoder_in, cfg.width, cfg.enc_blocks, cfg.dropout,
                              cfg.concat_input)
        self.to_latent = nn.Linear(cfg.width, 2 * cfg.latent_dim)
        # z passes the BatchNorm untouched (it is already standard normal).
        self.decoder = _Stack(cfg.condition_dim, cfg.width, cfg.dec_blocks, cfg.dropout,
                              cfg.concat_input, passthrough=cfg.latent_dim)
        self.head = nn.Linear(cfg.width, cfg.decoder_out)

    # ------------------------------------------------------------------------------ checks
    def _condition(self, shape, object_translation, bps) -> torch.Tensor:
        cfg = self.config
        check_shape("shape", shape, ("B", cfg.shape_dim))
        batch = shape.shape[0]
        check_shape("object_translation", object_translation, (batch, 3))
        check_shape("bps", bps, (batch, cfg.n_bps))
        return torch.cat([shape, object_translation, bps], dim=1)

    # ------------------------------------------------------------------------------ parts
    def encode(
        self,
        rotations: torch.Tensor,
        translation: torch.Tensor,
        shape: torch.Tensor,
        object_translation: torch.Tensor,
        body_offsets: torch.Tensor,
        body_vertices: torch.Tensor,
        bps: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior ``q(z | grasp, object)``: mean and standard deviation, each (B, L).

        Args:
            rotations: (B, J, 3, 3) joint rotations, approach frame.
            translation: (B, 3) root position, meters.
            shape: (B, S) body shape.
            object_translation: (B, 3) object centre, meters.
            body_offsets: (B, N, 3) body-sample vertices to the nearest object points, meters.
            body_vertices: (B, N, 3) body-sample vertices, meters.
            bps: (B, K) object BPS distances, meters.
        """
        cfg = self.config
        cond = self._condition(shape, object_translation, bps)
        batch = cond.shape[0]
        check_shape("rotations", rotations, (batch, cfg.num_joints, 3, 3))
        check_shape("translation", translation, (batch, 3))
        check_shape("body_offsets", body_offsets, (batch, cfg.n_body_vertices, 3))
        check_shape("body_vertices", body_vertices, (batch, cfg.n_body_vertices, 3))
        x = torch.cat([rotmat_to_6d(rotations).flatten(1), translation, body_offsets.flatten(1),
                       body_vertices.flatten(1), cond], dim=1)
        mean, raw = self.to_latent(self.encoder(x)).chunk(2, dim=1)
        return mean, F.softplus(raw) + 1e-6

    def decode(
        self, z: torch.Tensor, shape: torch.Tensor, object_translation: torch.Tensor,
        bps: torch.Tensor,
    ) -> GNetOutput:
        """Decode latent codes ``z`` (B, L) for bodies ``shape`` (B, S) and objects
        (``object_translation`` (B, 3) meters, ``bps`` (B, K)) into a :class:`GNetOutput`."""
        cfg = self.config
        cond = self._condition(shape, object_translation, bps)
        check_shape("z", z, (cond.shape[0], cfg.latent_dim))
        out = self.head(self.decoder(cond, passthrough=z))
        j6 = cfg.num_joints * 6
        pose6d = out[:, :j6].reshape(-1, cfg.num_joints, 6)
        head = out[:, j6 + 3: j6 + 6]
        return GNetOutput(
            rotations=rot6d_to_rotmat(pose6d),
            pose6d=pose6d,
            translation=out[:, j6: j6 + 3],
            head_direction=head / head.norm(dim=1, keepdim=True).clamp_min(1e-8),
            hand_offsets=out[:, j6 + 6:].reshape(-1, cfg.n_hand_vertices, 3),
            z=z,
        )

    def forward(
        self,
        rotations: torch.Tensor,
        translation: torch.Tensor,
        shape: torch.Tensor,
        object_translation: torch.Tensor,
        body_offsets: torch.Tensor,
        body_vertices: torch.Tensor,
        bps: torch.Tensor,
        use_mean: bool = False,
    ) -> GNetOutput:
        """Encode a grasp and decode it back (training); arguments as :meth:`encode`.

        ``use_mean`` decodes the posterior mean instead of a sample (validation).
        """
        mean, std = self.encode(rotations, translation, shape, object_translation,
                                body_offsets, body_vertices, bps)
        z = mean if use_mean else mean + std * torch.randn_like(std)
        out = self.decode(z, shape, object_translation, bps)
        out.mean, out.std = mean, std
        return out

    @torch.no_grad()
    def sample(
        self,
        shape: torch.Tensor,
        object_translation: torch.Tensor,
        bps: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> GNetOutput:
        """Decode z drawn from the prior N(0, I) (arguments as :meth:`decode`); call
        ``eval()`` first. ``generator`` drives the draw (deterministic per seed)."""
        z = torch.randn(shape.shape[0], self.config.latent_dim, generator=generator,
                        device=shape.device, dtype=shape.dtype)
        return self.decode(z, shape, object_translation, bps)

    @torch.no_grad()
    def init_output(
        self, pose6d: torch.Tensor, translation: torch.Tensor, head_direction: torch.Tensor,
        hand_offsets: torch.Tensor, weight_scale: float = 0.1,
    ) -> None:
        """Start the decoder's output at a data mean: its bias becomes the mean of (N, J, 6)
        ``pose6d``, (N, 3) ``translation``, (N, 3) ``head_direction`` and (N, H, 3)
        ``hand_offsets`` (training examples) and its weights shrink by ``weight_scale``, so
        training begins near the average grasp instead of at the origin."""
        mean = torch.cat([pose6d.flatten(1), translation, head_direction,
                          hand_offsets.flatten(1)], dim=1).mean(0)
        if mean.shape != (self.config.decoder_out,):
            raise ValueError(f"the output mean has {mean.shape[0]} values, the decoder "
                             f"{self.config.decoder_out}; pass tensors shaped as documented.")
        self.head.bias.copy_(mean.to(self.head.bias))
        self.head.weight.mul_(weight_scale)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
