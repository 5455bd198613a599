"""The room a goal image shows: P(room type | goal image), the rooms channel's prior for image goals (the kit's).

A planner with `PlannerConfig.plan_rooms` shades each typed room of its plan crop by how often an object goal's
category is found in a room of that type (`geometry.typedrooms.goal_weights`). An image goal names no category,
but its view shows the room around the goal: a kitchen's counters, a bathroom's tiles. With
`PlannerConfig.image_rooms` the planner holds a `RoomGuess`, a small CNN trained on the goal views of the
training apartments' image episodes to tell the room type their goal lies in (`train.roomguess`), and shades an
image goal's rooms by its guess, scaled as the object goals' prior is (1 for the likeliest type).

The network is frozen inside the planner: trained before the planner, on its own loss, and stored with the
planner's weights so that a checkpoint carries it.
"""
from __future__ import annotations

import torch
from torch import nn

from ..geometry.catalogue import ROOM_TYPES


class RoomGuess(nn.Module):
    """Goal image (B, 3, S, S) float RGB in [0, 1] -> (B, len(ROOM_TYPES)) logits of the room type it shows.

    Four stride-2 convolutions (16, 32, 64, 64 channels), global average pooling, dropout and one linear layer:
    about 60 k weights, any input size S >= 16."""

    def __init__(self, dropout: float = 0.3):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(3, 16, 5, 2, 2), nn.ReLU(), nn.Conv2d(16, 32, 3, 2, 1), nn.ReLU(),
            nn.Conv2d(32, 64, 3, 2, 1), nn.ReLU(), nn.Conv2d(64, 64, 3, 2, 1), nn.ReLU(),
            nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Dropout(dropout), nn.Linear(64, len(ROOM_TYPES)))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"RoomGuess takes (B, 3, S, S) RGB images, got shape {tuple(images.shape)}")
        return self.net(images)

    @torch.no_grad()
    def weights(self, images: torch.Tensor) -> torch.Tensor:
        """(B, len(ROOM_TYPES)) float: P(room type | image) per row divided by its largest, in eval mode (1 for
        the likeliest type), the scale of `typedrooms.goal_weights`."""
        was = self.training
        self.eval()
        p = torch.softmax(self.forward(images).float(), dim=1)
        self.train(was)
        return p / p.amax(dim=1, keepdim=True)
