"""MNet: the auto-regressive motion network that in-paints the approach to a goal grasp
(DESIGN §7).

Frame: everything MNet reads and writes is in the *current frame's body frame*
(:func:`goalgrasp.features.body_frame`: z-up, meters, x forward on the ground, origin under the
root); the inputs are a :class:`~goalgrasp.features.WindowInputs`
(:func:`goalgrasp.features.window_inputs`).

Output, for each of the F future frames (F = ``future_frames``: 1, 5 or 10): the pose change
of every joint (6D of ``R_c^T R_f``), the root translation change (3, meters), the offsets of
the N body-sample vertices from their current positions (N x 3) and the change of the H
right-hand-to-goal vectors (H x 3).

Layout (sizes in :class:`MNetConfig`): BatchNorm of the flattened input (~9,400 numbers), a
Linear to ``width`` units (LeakyReLU(0.2); a plain projection, since a residual block's skip
would need a second input-sized matrix), ``blocks`` residual blocks of ``width`` units
(:class:`~goalgrasp.models.blocks.ResBlock`); then one Linear to a
``frame_width`` code per future frame (LeakyReLU), and one Linear shared by the frames from a
code to that frame's outputs (with ``contacts``, a second small Linear from the code gives
the frame's two foot-contact logits). Sharing the last layer keeps the network small (the
outputs are F x ~2,000 numbers) while each frame keeps its own code. The output is
``mean + std * raw`` with per-output ``mean`` and ``std`` buffers set from the training
targets (:meth:`MNet.init_output`), so every output starts at its data scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from goalgrasp._checks import check_shape
from goalgrasp._config import DictConfig
from goalgrasp.features import WindowInputs
from goalgrasp.models.blocks import ResBlock
from goalgrasp.rotations import rot6d_to_rotmat, rotmat_to_6d

__all__ = ["MNetConfig", "MNetOutput", "MNet"]


@dataclass
class MNetConfig(DictConfig):
    """Every size of MNet (saved with each checkpoint).

    The defaults (about 5.7 M parameters, a 23 MB float32 file) suit the Anny backend.
    """

    num_joints: int = 76
    """J, joints of the body backend (Anny ``anny-notoes``: 76)."""
    shape_dim: int = 6
    """S, shape parameters of the backend."""
    n_body_vertices: int = 400
    """N, body-sample vertices."""
    n_hand_vertices: int = 99
    """H, right-hand-sample vertices."""
    n_bps: int = 1024
    """K, basis points of the goal-hand BPS."""
    past_frames: int = 5
    """P, frames of pose and translation in the input."""
    future_frames: int = 10
    """F, frames predicted per step (the paper: 10; its ablation: 1, 5, 10)."""
    goal_body: bool = True
    """Input holds the goal body (``goal_offsets``, ``goal_root``)."""
    contacts: bool = False
    """Input holds the past foot contacts (``past_contacts``) and the network predicts the
    future ones (``MNetOutput.contact_logits``). False for checkpoints without the key."""
    width: int = 384
    """Units of every residual block."""
    blocks: int = 2
    """Residual blocks."""
    frame_width: int = 256
    """Size of each future frame's code."""
    dropout: float = 0.1
    """Dropout after each residual block (training only)."""

    def input_shapes(self) -> dict[str, tuple[int, ...]]:
        """Per-window shape of each input (without the batch dimension), in input order."""
        n, h = self.n_body_vertices, self.n_hand_vertices
        shapes = {
            "past_pose": (self.past_frames, self.num_joints, 6),
            "past_translation": (self.past_frames, 3),
            "shape": (self.shape_dim,),
            "vertices": (n, 3),
            "velocities": (n, 3),
            "hand_to_goal": (h, 3),
            "hand_attention": (h,),
            "goal_bps": (self.n_bps, 3),
        }
        if self.goal_body:
            shapes["goal_offsets"] = (n, 3)
            shapes["goal_root"] = (9,)
        if self.contacts:
            shapes["past_contacts"] = (self.past_frames, 2)
        return shapes

    @property
    def input_dim(self) -> int:
        return sum(int(torch.tensor(s).prod()) for s in self.input_shapes().values())

    @property
    def frame_out(self) -> int:
        """Outputs per future frame."""
        return self.num_joints * 6 + 3 + 3 * self.n_body_vertices + 3 * self.n_hand_vertices


@dataclass
class MNetOutput:
    """F predicted future frames, relative to the current one (its body frame, meters).

    Attributes:
        rotations: (B, F, J, 3, 3) pose change ``R_c^T R_f`` per joint.
        pose6d: (B, F, J, 6) the same in the 6D form, as decoded.
        translation: (B, F, 3) root translation change.
        vertex_offsets: (B, F, N, 3) body-sample vertex offsets from the current frame.
        hand_offsets: (B, F, H, 3) change of the hand-to-goal vectors from the current frame.
        contact_logits: (B, F, 2) logits of the future foot contacts (left, right; sigmoid
            gives :func:`~goalgrasp.features.foot_contacts`), or None without ``contacts``.
    """

    rotations: torch.Tensor
    pose6d: torch.Tensor
    translation: torch.Tensor
    vertex_offsets: torch.Tensor
    hand_offsets: torch.Tensor
    contact_logits: torch.Tensor | None = None


def _identity6d(joints: int) -> torch.Tensor:
    return rotmat_to_6d(torch.eye(3)).repeat(joints)


class MNet(nn.Module):
    """The MNet regressor (module docstring). Build with an :class:`MNetConfig`."""

    def __init__(self, config: MNetConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or MNetConfig()
        if cfg.blocks < 1 or cfg.future_frames < 1 or cfg.past_frames < 1:
            raise ValueError(f"MNet needs blocks, future_frames and past_frames >= 1, got "
                             f"{cfg.blocks}, {cfg.future_frames}, {cfg.past_frames}.")
        self.norm = nn.BatchNorm1d(cfg.input_dim)
        self.inp = nn.Linear(cfg.input_dim, cfg.width)
        self.blocks = nn.Sequential(
            *[ResBlock(cfg.width, cfg.width, dropout=cfg.dropout) for _ in range(cfg.blocks)])
        self.frames = nn.Linear(cfg.width, cfg.future_frames * cfg.frame_width)
        self.act = nn.LeakyReLU(0.2)
        self.head = nn.Linear(cfg.frame_width, cfg.frame_out)
        self.contact_head = nn.Linear(cfg.frame_width, 2) if cfg.contacts else None
        mean = torch.zeros(cfg.future_frames, cfg.frame_out)
        mean[:, : cfg.num_joints * 6] = _identity6d(cfg.num_joints)
        self.register_buffer("out_mean", mean)
        self.register_buffer("out_std", torch.full((cfg.future_frames, cfg.frame_out), 0.01))

    def flatten_inputs(self, inputs: WindowInputs) -> torch.Tensor:
        """(B, input_dim) from the window inputs (each checked against
        :meth:`MNetConfig.input_shapes`; the others, e.g. ``current_rotations``, are
        ignored)."""
        if not isinstance(inputs, WindowInputs):
            raise TypeError(f"MNet inputs must be a WindowInputs, got {type(inputs).__name__}; "
                            "build them with goalgrasp.features.window_inputs (or "
                            "WindowInputs.from_dict for a batch dict).")
        shapes = self.config.input_shapes()
        missing = [k for k in shapes if getattr(inputs, k) is None]
        if missing:
            raise ValueError(f"MNet inputs lack {missing}; build them with "
                             "goalgrasp.features.window_inputs.")
        batch = inputs.shape.shape[0]
        parts = []
        for key, shape in shapes.items():
            value = getattr(inputs, key)
            check_shape(key, value, (batch, *shape))
            parts.append(value.reshape(batch, -1))
        return torch.cat(parts, dim=1)

    def forward(self, inputs: WindowInputs) -> MNetOutput:
        """Predict the next F frames of B windows (``inputs``: (B, ...) tensors of
        :func:`goalgrasp.features.window_inputs`)."""
        cfg = self.config
        x = self.norm(self.flatten_inputs(inputs))
        h = self.blocks(self.act(self.inp(x)))
        code = self.act(self.frames(h)).reshape(-1, cfg.future_frames, cfg.frame_width)
        out = self.out_mean + self.out_std * self.head(code)
        j6, n3 = cfg.num_joints * 6, 3 * cfg.n_body_vertices
        batch, frames = out.shape[:2]
        pose6d = out[..., :j6].reshape(batch, frames, cfg.num_joints, 6)
        return MNetOutput(
            rotations=rot6d_to_rotmat(pose6d),
            pose6d=pose6d,
            translation=out[..., j6: j6 + 3],
            vertex_offsets=out[..., j6 + 3: j6 + 3 + n3].reshape(batch, frames, -1, 3),
            hand_offsets=out[..., j6 + 3 + n3:].reshape(batch, frames, -1, 3),
            contact_logits=None if self.contact_head is None else self.contact_head(code),
        )

    @staticmethod
    def pack_targets(pose6d: torch.Tensor, translation: torch.Tensor,
                     vertex_offsets: torch.Tensor, hand_offsets: torch.Tensor) -> torch.Tensor:
        """(B, F, frame_out) raw outputs from their parts ((B, F, J, 6), (B, F, 3),
        (B, F, N, 3), (B, F, H, 3)), in the order :meth:`forward` reads them."""
        batch, frames = translation.shape[:2]
        return torch.cat([pose6d.reshape(batch, frames, -1), translation,
                          vertex_offsets.reshape(batch, frames, -1),
                          hand_offsets.reshape(batch, frames, -1)], dim=-1)

    @torch.no_grad()
    def init_output(self, mean: torch.Tensor, std: torch.Tensor, floor: float = 1e-3,
                    weight_scale: float = 0.1) -> None:
        """Set the output scale from training targets: ``mean`` and ``std`` (F, frame_out)
        (see :meth:`pack_targets`); ``std`` is floored at ``floor``. The head's weights shrink
        by ``weight_scale`` and its bias is zeroed, so training starts near the mean."""
        want = (self.config.future_frames, self.config.frame_out)
        if tuple(mean.shape) != want or tuple(std.shape) != want:
            raise ValueError(f"mean and std must have shape {want}, got {tuple(mean.shape)} and "
                             f"{tuple(std.shape)}.")
        self.out_mean.copy_(mean.to(self.out_mean))
        self.out_std.copy_(std.clamp_min(floor).to(self.out_std))
        self.head.weight.mul_(weight_scale)
        self.head.bias.zero_()

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
