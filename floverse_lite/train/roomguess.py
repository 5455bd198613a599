"""Training `models.roomguess.RoomGuess`: the room type an image goal's view shows, from a collected dataset.

`image_goal_rooms(dataset, scenes, size)` gathers the image episodes of the given scenes: each one's goal view
(`goal_rgb` of its episode file, resized as the planner reads goal images) and the type of the room its goal
object lies in (the object's room in objects_<L>.json, typed by rooms_<L>.json; `NO_ROOM` where the room has
no type). `fit_room_guess` trains the network on them with cross-entropy (horizontal flips; the untyped ones
left out), `room_accuracy` scores it, and `image_room_weights` gives each image episode's weights for the
rooms channel (`RoomGuess.weights`). `train.trainer` runs them before a planner with
`PlannerConfig.image_rooms` builds its samples: fitted on the training scenes, scored on the held-out ones.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from ..data.collect import load_episode_npz
from ..data.rooms import load_rooms
from ..errors import EpisodeError
from ..geometry.catalogue import ROOM_TYPES
from ..geometry.typedrooms import NO_ROOM
from ..models.inputs import image_input
from ..models.roomguess import RoomGuess

# on the full run's 200 training apartments at 64 px (292 image goals fitted, 32 held out): 0.75-0.78 held out
FIT_STEPS, FIT_BATCH, FIT_LR = 1500, 64, 2e-3


def image_goal_rooms(root, scenes, size: int) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(images (N, size, size, 3) uint8, room type index (N,) int64 into ROOM_TYPES or NO_ROOM, episode ids)
    of every image episode of `scenes` (names under root/scenes)."""
    root = Path(root)
    images, labels, ids = [], [], []
    for scene in scenes:
        d = root / "scenes" / scene
        objects, rooms = {}, {}
        for line in (d / "episodes.jsonl").read_text().splitlines():
            ep = json.loads(line)
            if ep["goal_type"] != "image":
                continue
            level = int(ep["level"])
            if level not in objects:
                path = d / f"objects_{level}.json"
                kept = json.loads(path.read_text())["kept"] if path.is_file() else []
                objects[level] = {int(o["id"]): int(o.get("room", -1)) for o in kept}
                typed = load_rooms(root, scene, level)
                rooms[level] = typed.type_of() if typed is not None else {}
            t = rooms[level].get(objects[level].get(int(ep.get("object_id", -1)), -1))
            a = load_episode_npz(d / "episodes" / f"{ep['episode_id']}.npz")
            if "goal_rgb" not in a:
                raise EpisodeError(f"{d / 'episodes' / ep['episode_id']}.npz holds no goal_rgb, which an image "
                                   "episode's file must: collect the dataset again")
            images.append(image_input(a["goal_rgb"], size))
            labels.append(ROOM_TYPES.index(t) if t is not None else NO_ROOM)
            ids.append(ep["episode_id"])
    return (np.stack(images) if images else np.zeros((0, size, size, 3), np.uint8),
            np.asarray(labels, np.int64), ids)


def _tensor(images: np.ndarray) -> torch.Tensor:
    """(N, S, S, 3) uint8 -> (N, 3, S, S) float in [0, 1]."""
    return torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255.0


def fit_room_guess(images: np.ndarray, labels: np.ndarray, seed: int = 0, steps: int = FIT_STEPS,
                   batch: int = FIT_BATCH, lr: float = FIT_LR) -> RoomGuess:
    """A RoomGuess trained on the typed ones of (images (N, S, S, 3) uint8, labels (N,)) with AdamW and
    cross-entropy, random horizontal flips; in eval mode, its weights frozen. EpisodeError when none is typed."""
    keep = labels != NO_ROOM
    if not keep.any():
        raise EpisodeError("no image goal lies in a typed room: the dataset needs rooms_<L>.json files "
                           "(floverse_lite.data.rooms.add_typed_rooms) and image episodes")
    x, y = _tensor(images[keep]), torch.from_numpy(labels[keep])
    torch.manual_seed(seed)
    net = RoomGuess()
    opt = torch.optim.AdamW(net.parameters(), lr, weight_decay=1e-3)
    g = torch.Generator().manual_seed(seed)
    net.train()
    for _ in range(steps):
        b = torch.randint(len(y), (batch,), generator=g)
        xb = x[b]
        flip = torch.rand(len(b), generator=g) < 0.5
        xb = torch.where(flip[:, None, None, None], xb.flip(-1), xb)
        loss = torch.nn.functional.cross_entropy(net(xb), y[b])
        opt.zero_grad()
        loss.backward()
        opt.step()
    return net.eval().requires_grad_(False)


def room_accuracy(net: RoomGuess, images: np.ndarray, labels: np.ndarray) -> float | None:
    """The share of the typed images whose likeliest room type is theirs (None when none is typed)."""
    keep = labels != NO_ROOM
    if not keep.any():
        return None
    with torch.no_grad():
        guess = net.eval()(_tensor(images[keep])).argmax(1).numpy()
    return float(np.mean(guess == labels[keep]))


def image_room_weights(net: RoomGuess, images: np.ndarray, ids: list[str]) -> dict[str, np.ndarray]:
    """{episode id: (len(ROOM_TYPES),) float32 weights}: `RoomGuess.weights` of each image."""
    if not ids:
        return {}
    w = net.weights(_tensor(images)).numpy().astype(np.float32)
    return dict(zip(ids, w))
