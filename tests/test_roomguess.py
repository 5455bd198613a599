"""The room type an image goal shows (`models.roomguess`, `train.roomguess`) and the planner's `image_rooms`."""
import numpy as np
import pytest
import torch

from floverse_lite.errors import EpisodeError
from floverse_lite.geometry.catalogue import ROOM_TYPES
from floverse_lite.geometry.floorplan import FloorPlan
from floverse_lite.geometry.sceneio import load_scene
from floverse_lite.geometry.typedrooms import NO_ROOM, TypedRooms
from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner, plan_channels
from floverse_lite.models.policy import PlannerPolicy
from floverse_lite.models.roomguess import RoomGuess
from floverse_lite.samples import SAMPLES_DIR
from floverse_lite.sim.episode import Task
from floverse_lite.train.roomguess import fit_room_guess, image_goal_rooms, image_room_weights, room_accuracy

TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16, history=2)
DATA = SAMPLES_DIR / "dataset"


def test_the_guess_gives_one_weight_per_room_type_scaled_to_its_likeliest():
    torch.manual_seed(0)
    net = RoomGuess()
    w = net.weights(torch.rand(3, 3, 32, 32))
    assert w.shape == (3, len(ROOM_TYPES)) and torch.allclose(w.amax(1), torch.ones(3)) and (w > 0).all()
    assert net.training                                        # weights() leaves the mode as it found it
    with pytest.raises(ValueError, match=r"\(B, 3, S, S\)"):
        net(torch.rand(3, 32, 32))


def test_fitting_learns_rooms_that_images_show_and_refuses_untyped_goals():
    """A room told by its colour: reddish images in kitchens, greenish in bathrooms, held-out ones guessed right."""
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 2, 80)
    images = rng.integers(0, 60, (80, 16, 16, 3)).astype(np.uint8)
    images[labels == 0, :, :, 0] += 180
    images[labels == 1, :, :, 1] += 180
    labels = np.where(labels == 0, ROOM_TYPES.index("kitchen"), ROOM_TYPES.index("bathroom"))
    labels[:5] = NO_ROOM                                       # untyped: left out of the fit and the score
    net = fit_room_guess(images[:60], labels[:60], steps=150)
    assert not any(p.requires_grad for p in net.parameters()) and not net.training
    assert room_accuracy(net, images[60:], labels[60:]) == 1.0
    w = image_room_weights(net, images[60:62], ["a", "b"])
    assert set(w) == {"a", "b"} and w["a"].shape == (len(ROOM_TYPES),) and w["a"].max() == 1.0
    assert int(np.argmax(w["a"])) == labels[60]
    assert room_accuracy(net, images[:5], labels[:5]) is None
    with pytest.raises(EpisodeError, match="typed room"):
        fit_room_guess(images[:5], labels[:5], steps=1)


def test_image_goal_rooms_reads_each_image_episode_s_view_and_room():
    from floverse_lite.train.samples import train_scenes

    scenes = train_scenes(DATA)
    images, labels, ids = image_goal_rooms(DATA, scenes, 16)
    assert images.shape == (len(ids), 16, 16, 3) and images.dtype == np.uint8 and len(labels) == len(ids) > 0
    assert all("_image" in i for i in ids) and (labels != NO_ROOM).any()
    assert set(labels[labels != NO_ROOM]) <= set(range(len(ROOM_TYPES)))


def test_image_rooms_is_the_rooms_channel_of_image_goals_in_training_and_in_closed_loop(tmp_path):
    from floverse_lite.data.rooms import dataset_room_prior
    from floverse_lite.train.samples import PlannerSamples, train_scenes

    with pytest.raises(ValueError, match="plan_rooms"):
        PlannerConfig.lite(plan_view="ego_route", image_rooms=True)
    assert "image_rooms" not in PlannerConfig.lite(plan_view="ego_route", plan_rooms=True).to_dict()
    scenes = train_scenes(DATA)
    cfg = PlannerConfig.lite(plan_view="ego_route", plan_rooms=True, image_rooms=True,
                             room_prior=dataset_room_prior(DATA, scenes), **TINY)
    assert plan_channels(cfg) == 2 and PlannerConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="image_room_weights"):
        PlannerSamples(DATA, scenes, cfg, max_episodes=3)
    images, labels, ids = image_goal_rooms(DATA, scenes, cfg.image_size)
    net = fit_room_guess(images, labels, steps=20)
    weights = image_room_weights(net, images, ids)
    samples = PlannerSamples(DATA, scenes, cfg, max_episodes=6, image_room_weights=weights)
    assert samples.ego.shape[1] == 3                           # plan, the category's rooms, the goal view's rooms
    kinds = np.array([samples.episodes[e].goal_type for e in samples.episode])
    view = samples.ego[:, 2].reshape(len(samples), -1).max(1) > 0
    assert view.any() and not (view & (kinds != "image")).any()
    i = np.flatnonzero(view)[:1].repeat(3)                     # one image-episode sample, its modality drawn 3 ways
    b = samples.batch(i, torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]))
    assert b["plan"].shape[1] == 2
    assert torch.equal(b["plan"][0, 1], torch.from_numpy(samples.ego[i[0], 2]).float() / 255.0)   # image drawn
    assert torch.equal(b["plan"][1, 1], torch.from_numpy(samples.ego[i[0], 1]).float() / 255.0)   # label drawn
    assert not b["plan"][2, 1].any()                                                                # point drawn

    torch.manual_seed(0)
    planner = ThreeDiffPlanner(cfg)
    planner.room_guess.load_state_dict(net.state_dict())
    assert not any(p.requires_grad for p in planner.room_guess.parameters())
    pol = PlannerPolicy(planner)
    scene = load_scene(SAMPLES_DIR / "scenes" / "apartment_0000")
    plan = FloorPlan.load(DATA / "scenes" / "apartment_0000" / "floorplan_0.png")
    rooms = TypedRooms.from_scene(scene, 0)
    goal = images[0].repeat(6, 0).repeat(6, 1)                 # (96, 96, 3): resized back to 16 px by the policy
    state = pol.reset(Task("image", plan, goal_image=goal, rooms=rooms))
    want = net.weights(torch.from_numpy(images[:1]).permute(0, 3, 1, 2).float() / 255.0)[0].numpy()
    assert np.allclose(state.ego.room_weights, want)
    plain = PlannerPolicy(ThreeDiffPlanner(PlannerConfig.lite(plan_view="ego_route", plan_rooms=True,
                                                              room_prior=cfg.room_prior, **TINY)))
    assert not plain.reset(Task("image", plan, goal_image=goal, rooms=rooms)).ego.room_weights.any()


def test_training_fits_the_guess_first_keeps_it_frozen_and_resumes_with_its_own(tmp_path, monkeypatch):
    from floverse_lite.models.checkpoint import load_checkpoint
    from floverse_lite.train import roomguess
    from floverse_lite.train.trainer import TrainConfig, train

    monkeypatch.setattr(roomguess, "FIT_STEPS", 30)            # a short fit: what is tested is how it is kept

    cfg = PlannerConfig.lite(plan_view="ego_route", plan_rooms=True, image_rooms=True, **TINY)
    tc = TrainConfig(steps=2, batch_size=8, eval_every=1, max_episodes=6, heldout_samples=8, lr=1e-3)
    train(DATA, tmp_path, cfg, tc, progress=False)
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    guess = {k: v for k, v in state["model"].items() if k.startswith("room_guess.")}
    assert guess and all(torch.equal(v, state["ema"][k]) for k, v in guess.items())
    fresh = RoomGuess().state_dict()
    assert not all(torch.equal(v, fresh[k.removeprefix("room_guess.")]) for k, v in guess.items())   # fitted
    train(DATA, tmp_path, cfg, TrainConfig(**{**tc.__dict__, "steps": 3}), progress=False)           # resumed
    again = load_checkpoint(tmp_path / "checkpoint.pt")
    assert again["step"] == 3 and all(torch.equal(v, again["ema"][k]) for k, v in guess.items())
    assert all(torch.equal(v, again["model"][k]) for k, v in guess.items())        # frozen through both runs
    pol = PlannerPolicy.load(tmp_path / "checkpoint.pt")
    assert pol.config.image_rooms and not any(p.requires_grad for p in pol.model.room_guess.parameters())
