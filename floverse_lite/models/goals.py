"""Goal conditions with a one-hot modality mask (paper §5.1).

One planner serves three goal types. Each has its own condition network:

    point   c_p = MLP(g)                         g: the goal (x, y) in the agent frame, metres
    image   c_i = MLP(E(I_t) ⊕ E(g_image))       E: the goal-image encoder, applied to the current view too
    object  c_o = MLP(T(I_t) ⊕ T(label))         T(label): frozen label embedding (`labels`, 384-d);
                                                 T(I_t): the kit's own image feature of the current view

and the goal condition is c_g = Linear(m_p c_p + m_o c_o + m_i c_i ⊕ m), with m the one-hot
modality mask over (point, object, image) (`GOAL_TYPES` order). Training draws one
available modality per sample (`draw_modality`) and masks the others, so the
network learns every goal type and tells them apart by m. The point branch sees
the goal through (x, y) / 5 m and log(1 + distance) so far goals stay in range.

Shapes (B batch): goal_point (B, 2); image_now, goal_image_feat (B, F) encoder features;
object_now (B, F); label (B, 384); mask (B, 3) float -> (B, out_dim).
"""
from __future__ import annotations

import torch
from torch import nn

from ..sim.episode import GOAL_TYPES

POINT_SCALE = 5.0   # metres


def mlp(i: int, h: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.SiLU(), nn.Linear(h, o))


def point_features(goal_point: torch.Tensor) -> torch.Tensor:
    """(B, 2) agent-frame goal (m) -> (B, 3): [x / 5, y / 5, log(1 + distance)]."""
    d = goal_point.norm(dim=-1, keepdim=True)
    return torch.cat([goal_point / POINT_SCALE, torch.log1p(d)], dim=-1)


class GoalCondition(nn.Module):
    """c_g from the three branches and the modality mask (see the module docstring)."""

    def __init__(self, feat_dim: int, label_dim: int, out_dim: int, hidden: int = 128):
        super().__init__()
        self.point = mlp(3, hidden, out_dim)
        self.image = mlp(2 * feat_dim, hidden, out_dim)
        self.object_now = nn.Linear(feat_dim, label_dim)      # T(I_t): the kit's image feature into label space
        self.object = mlp(2 * label_dim, hidden, out_dim)
        self.out = nn.Linear(out_dim + len(GOAL_TYPES), out_dim)

    def forward(self, goal_point, image_now, goal_image_feat, object_now, label, mask) -> torch.Tensor:
        mask = mask.float()
        c = (mask[:, 0:1] * self.point(point_features(goal_point))
             + mask[:, 1:2] * self.object(torch.cat([self.object_now(object_now), label], -1))
             + mask[:, 2:3] * self.image(torch.cat([image_now, goal_image_feat], -1)))
        return self.out(torch.cat([c, mask], -1))


def draw_modality(available: torch.Tensor, allowed, generator: torch.Generator | None = None) -> torch.Tensor:
    """One modality per sample, uniformly among those available and allowed: (B, 3) bool -> (B, 3) float one-hot.

    available: (B, 3) bool, what each sample's episode has (point always; object/image for their episodes).
    allowed: the modalities being trained (names from GOAL_TYPES), e.g. ("point",) for a point-only planner.
    A sample with none of them gets an all-zero mask (and should be dropped by the caller).
    """
    allow = torch.tensor([g in allowed for g in GOAL_TYPES], dtype=torch.bool)
    ok = available.bool() & allow[None]
    score = torch.rand(ok.shape, generator=generator) * ok - (~ok).float()    # unavailable: -1
    pick = score.argmax(dim=1)
    one = torch.nn.functional.one_hot(pick, len(GOAL_TYPES)).float()
    return one * ok.any(dim=1, keepdim=True).float()
