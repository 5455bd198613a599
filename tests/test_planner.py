"""The ThreeDiff planner: configs, goal masking, floor-plan views, the network, the policy (paper §5.1)."""
import numpy as np
import pytest
import torch

from floverse_lite.geometry.floorplan import FloorPlan
from floverse_lite.geometry.grid import GridFrame
from floverse_lite.models.goals import GoalCondition, draw_modality
from floverse_lite.models.planner import PlannerConfig, ThreeDiffPlanner
from floverse_lite.models.planviews import EgocentricView, RouteField, global_view
from floverse_lite.models.policy import PlannerPolicy
from floverse_lite.sim.episode import Task

TINY = dict(width=4, feat_dim=16, d_model=16, attn_heads=2, attn_layers=1, cond_dim=32, down_dims=(8, 16),
            image_size=16, plan_size=16)


def corridor_plan():
    """A 6 x 4 m plan at 5 cm/px: outer walls, and an inner wall at x = 3 m with a 1 m door at y in [2.5, 3.5]."""
    img = np.full((80, 120), 255, np.uint8)
    img[:4], img[-4:], img[:, :4], img[:, -4:] = 0, 0, 0, 0
    img[:, 58:62] = 0                # x in [2.9, 3.1] m
    img[10:30, 58:62] = 255          # rows 10..30 = y 3.5 .. 2.5 (origin y = 4)
    return FloorPlan(img, GridFrame(0.05, (0.0, 4.0), img.shape), 0, 0.0, 1.25)


def batch(cfg, B=4):
    L, S = cfg.history, cfg.image_size
    g = torch.Generator().manual_seed(0)
    return dict(rgb=torch.rand(B, L, 3, S, S, generator=g), depth=torch.rand(B, L, 1, S, S, generator=g) * 3,
                hist_pose=torch.randn(B, L, 3, generator=g), hist_mask=torch.ones(B, L, dtype=torch.bool),
                goal_point=torch.randn(B, 2, generator=g), goal_image=torch.rand(B, 3, S, S, generator=g),
                goal_label=torch.randn(B, 384, generator=g), goal_mask=torch.eye(3)[[0, 1, 2, 0]][:B],
                plan=torch.rand(B, 1, cfg.plan_size, cfg.plan_size, generator=g),
                route=torch.tensor([[1.0, 0.5, 1.0]]).repeat(B, 1),
                target=torch.cumsum(torch.full((B, 16, 2), 0.05), 1))


def test_configs():
    lite, paper = PlannerConfig.lite(), PlannerConfig.paper()
    assert (paper.encoder, paper.history, paper.attn_heads, paper.attn_layers, paper.down_dims, paper.plan_view) == \
        ("efficientnet", 8, 4, 4, (64, 128, 256), "global")
    assert lite.encoder == "small" and lite.plan_view == "route"
    assert PlannerConfig.from_dict(lite.to_dict()) == lite
    with pytest.raises(ValueError, match="plan_view"):
        PlannerConfig.lite(plan_view="map")
    with pytest.raises(ValueError, match="modalities"):
        PlannerConfig.lite(modalities=("audio",))
    with pytest.raises(ValueError, match="unknown"):
        PlannerConfig.from_dict({**lite.to_dict(), "colour": 1})


def test_draw_modality():
    avail = torch.tensor([[True, False, False], [True, True, True]] * 200)
    g = torch.Generator().manual_seed(0)
    m = draw_modality(avail, ("point", "object", "image"), g)
    assert torch.equal(m.sum(1), torch.ones(400))
    assert bool((m[0::2, 0] == 1).all())                      # only point available
    share = m[1::2].mean(0)
    assert bool((share > 0.25).all() and (share < 0.42).all())  # uniform among three
    only = draw_modality(avail, ("image",), g)
    assert bool((only[0::2].sum(1) == 0).all()) and bool((only[1::2, 2] == 1).all())


def test_goal_mask_hides_other_modalities():
    torch.manual_seed(0)
    gc = GoalCondition(8, 384, 16)
    B = 3
    args = [torch.randn(B, 2), torch.randn(B, 8), torch.randn(B, 8), torch.randn(B, 8), torch.randn(B, 384)]
    point = torch.tensor([[1.0, 0, 0]]).repeat(B, 1)
    a = gc(*args, point)
    other = [args[0]] + [x + 5 for x in args[1:]]             # change everything but the point
    assert torch.allclose(a, gc(*other, point))
    assert not torch.allclose(a, gc(args[0] + 1, *args[1:], point))
    image = torch.tensor([[0, 0, 1.0]]).repeat(B, 1)
    assert not torch.allclose(gc(*args, image), gc(*other, image))


def test_egocentric_view_is_heading_up():
    plan = corridor_plan()
    view = EgocentricView(plan, size=32, resolution=0.1)
    # agent at (2, 1) facing +x: the inner wall at x = 3 m is 1 m ahead -> 10 px above the centre row
    crop = view.crop(np.array([2.0, 1.0, 0.0]))
    assert crop.shape == (32, 32)
    assert crop[16 - 10, 16] < 0.5 and crop[16 - 10 + 4, 16] > 0.9 and crop[16, 16] > 0.9
    # facing -y (yaw -pi/2): the outer wall at y = 0 is 1 m ahead -> up again
    crop = view.crop(np.array([2.0, 1.0, -np.pi / 2]))
    assert crop[16 - 10, 16] < 0.5 and crop[16 - 5, 16] > 0.9
    # the same wall is to the agent's right (columns > centre) when it faces +x
    crop = view.crop(np.array([2.0, 1.0, 0.0]))
    assert crop[16, 16 + 10] < 0.5 and crop[16, 16 - 10] > 0.9
    assert global_view(plan, 16).shape == (16, 16)


def test_route_goes_through_the_door():
    plan = corridor_plan()
    field = RouteField(plan, goal_xy=[5.0, 1.0])
    start = np.array([1.0, 1.0, 0.0])
    path = field.path(start[:2], lookahead=20.0)
    assert np.linalg.norm(path[-1] - [5.0, 1.0]) < 0.15
    crossing = path[np.argmin(np.abs(path[:, 0] - 3.0))]
    assert 2.5 < crossing[1] < 3.5                           # through the door, not the wall
    sub = field.subgoal(start, lookahead=1.5)                  # agent frame: ahead and to the left (towards the door)
    assert 0.3 < np.linalg.norm(sub) <= 1.6 and sub[1] > 0.3
    near = field.subgoal(np.array([4.5, 1.0, np.pi]), lookahead=1.5)
    assert np.allclose(near, [-0.5, 0.0], atol=1e-6)          # the goal itself, behind the agent
    assert field.geodesic([1.0, 1.0]) > field.geodesic([4.0, 1.0])


@pytest.mark.parametrize("view", ["route", "egocentric", "global", "ego_route", "none"])
def test_planner_loss_and_samples(view):
    torch.manual_seed(0)
    cfg = PlannerConfig.lite(plan_view=view, **TINY)
    net = ThreeDiffPlanner(cfg)
    b = batch(cfg)
    loss = net.loss(b, torch.Generator().manual_seed(0))
    loss.backward()
    assert torch.isfinite(loss) and loss.item() > 0
    grads = [p.grad for p in net.unet.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    cond = net.condition_from_batch({k: v[:1] for k, v in b.items()})
    # the plan reaches the condition through the chosen view only: w/o F ignores it, the others read it
    other = {**{k: v[:1] for k, v in b.items()}, "plan": 1 - b["plan"][:1], "route": torch.tensor([[-1.0, -0.5, 1.0]])}
    moved = (net.condition_from_batch(other) - cond).abs().max().item()
    assert moved == 0.0 if view == "none" else moved > 1e-4
    a = net.sample_actions(cond, 5, torch.Generator().manual_seed(1))
    assert a.shape == (5, 16, 2)
    # one step is at most step_scale per axis (the clip of normalised samples)
    steps = torch.diff(a, dim=1, prepend=torch.zeros(5, 1, 2))
    assert steps.abs().max() <= cfg.step_scale + 1e-6
    assert torch.equal(a, net.sample_actions(cond, 5, torch.Generator().manual_seed(1)))


def test_policy_caches_frames_and_samples():
    torch.manual_seed(0)
    cfg = PlannerConfig.lite(**TINY)
    pol = PlannerPolicy(ThreeDiffPlanner(cfg))
    plan = corridor_plan()
    with pytest.raises(ValueError, match="goal_xy"):
        pol.reset(Task("point", plan))
    st = pol.reset(Task("point", plan, goal_xy=np.array([5.0, 1.0])))
    calls = []
    enc = pol.model.encode_frames
    pol.model.encode_frames = lambda r, d: calls.append(r.shape) or enc(r, d)
    rgb = np.zeros((96, 96, 3), np.uint8)
    depth = np.ones((96, 96, 1), np.float32)
    g = torch.Generator().manual_seed(0)
    out = pol.sample(st, rgb, depth, np.array([1.0, 1.0, 0.0]), 7, g)
    out2 = pol.sample(st, rgb, depth, np.array([1.2, 1.0, 0.0]), 7, g)
    assert out.shape == (7, 16, 2) and out.dtype == np.float64 and out2.shape == (7, 16, 2)
    assert calls == [(1, 3, 16, 16), (1, 3, 16, 16)]          # one new frame encoded per step
    assert len(st.frames) == cfg.history
    assert pol.route_subgoal(st, np.array([1.0, 1.0, 0.0]))[1] > 0.3
    st = pol.reset(Task("object", plan, category="sofa"))
    assert len(st.frames) == 0 and st.route is None            # no goal position: no route
    assert pol.sample(st, rgb, depth[..., 0], np.array([1.0, 1.0, 0.0]), 3, g).shape == (3, 16, 2)
    st = pol.reset(Task("image", plan, goal_image=rgb))
    assert pol.sample(st, rgb, depth, np.array([1.0, 1.0, 0.0]), 3, g).shape == (3, 16, 2)


def test_ego_route_reads_both_the_crop_and_the_route_and_the_policy_gives_each_where_it_can():
    torch.manual_seed(0)
    cfg = PlannerConfig.lite(plan_view="ego_route", **TINY)
    net = ThreeDiffPlanner(cfg)
    b = {k: v[:1] for k, v in batch(cfg).items()}
    cond = net.condition_from_batch(b)
    for key, other in (("plan", 1 - b["plan"]), ("route", torch.tensor([[-1.0, -0.5, 1.0]]))):
        assert (net.condition_from_batch({**b, key: other}) - cond).abs().max().item() > 1e-4, key
    pol = PlannerPolicy(net)
    plan = corridor_plan()
    st = pol.reset(Task("point", plan, goal_xy=np.array([5.0, 1.0])))
    assert st.route is not None and st.ego is not None
    st = pol.reset(Task("object", plan, category="sofa"))
    assert st.route is None and st.ego is not None             # no goal position: the crop only
    out = pol.sample(st, np.zeros((96, 96, 3), np.uint8), np.ones((96, 96), np.float32), np.array([1.0, 1.0, 0.0]),
                     3, torch.Generator().manual_seed(0))
    assert out.shape == (3, 16, 2) and np.isfinite(out).all()


def test_visited_channel_marks_the_walked_band_whatever_the_spacing_of_the_walked_points():
    view = EgocentricView(corridor_plan(), size=32, resolution=0.1)
    pose = np.array([2.0, 1.0, 0.0])                            # facing +x, centre pixel (16, 16)
    dense = np.stack([np.linspace(0.5, 2.0, 16), np.ones(16)], -1)    # walked from x = 0.5 m, 10 cm apart
    band = view.visited(dense, pose)
    assert band.shape == (32, 32) and set(np.unique(band)) <= {0.0, 1.0}
    assert band[16, 16] == 1 and band[16 + 12, 16] == 1        # here, and 1.2 m behind on the walked line
    assert band[16 - 15, 16] == 0 and band[16, 16 + 15] == 0   # 1.5 m ahead, 1.5 m to the right: not walked
    sparse = view.visited(dense[::5], pose)                     # the policy's calls, 50 cm apart
    assert (sparse != band).mean() < 0.01
    turned = view.visited(dense, np.array([2.0, 1.0, np.pi / 2]))   # facing +y: the walked line is on the left
    assert turned[16, 16 - 12] == 1 and turned[16, 16 + 12] == 0 and turned[16 + 12, 16] == 0


def test_plan_visited_gives_the_crop_a_second_channel_in_training_and_in_closed_loop():
    from floverse_lite.samples import SAMPLES_DIR
    from floverse_lite.train.samples import PlannerSamples, train_scenes

    with pytest.raises(ValueError, match="plan_visited"):
        PlannerConfig.lite(plan_view="route", plan_visited=True)
    assert "plan_visited" not in PlannerConfig.lite(plan_view="ego_route").to_dict()   # stored configs unchanged
    torch.manual_seed(0)
    cfg = PlannerConfig.lite(plan_view="ego_route", plan_visited=True, **TINY)
    data = SAMPLES_DIR / "dataset"
    samples = PlannerSamples(data, train_scenes(data)[:1], cfg, max_episodes=2)
    assert samples.ego.shape[1:] == (2, 16, 16)
    first, later = samples.ego[0, 1], samples.ego[5, 1]         # an episode's first state, and one further on
    assert later.sum() > first.sum() > 0                         # the band grows as the path is walked
    net = ThreeDiffPlanner(cfg)
    b = {k: v[:1] for k, v in batch(cfg).items()}
    b["plan"] = torch.rand(1, 2, 16, 16, generator=torch.Generator().manual_seed(2))
    cond = net.condition_from_batch(b)
    other = b["plan"].clone()
    other[:, 1] = 1 - other[:, 1]
    assert (net.condition_from_batch({**b, "plan": other}) - cond).abs().max().item() > 1e-4
    pol = PlannerPolicy(net)
    plan = corridor_plan()
    st = pol.reset(Task("object", plan, category="sofa"))
    seen = []
    enc = net.encode_plan
    net.encode_plan = lambda x: seen.append(x.clone()) or enc(x)
    rgb, depth = np.zeros((96, 96, 3), np.uint8), np.ones((96, 96), np.float32)
    for x in (1.0, 1.5, 2.0):
        pol.sample(st, rgb, depth, np.array([x, 1.0, 0.0]), 2, torch.Generator().manual_seed(0))
    assert [tuple(x.shape) for x in seen] == [(1, 2, 16, 16)] * 3
    walked = np.array([[1.0, 1.0], [1.5, 1.0], [2.0, 1.0]])
    want = EgocentricView(plan, 16, cfg.ego_resolution).visited(walked, np.array([2.0, 1.0, 0.0]))
    assert np.array_equal(seen[-1][0, 1].numpy(), want)          # the policy's band is the training one


def test_planner_options_from_the_command_line_are_typed_and_checked():
    c = PlannerConfig.lite().with_options(["image_size=64", "down_dims=32,64,128", "obs_rgb=false",
                                           "route_lookahead=2", "modalities=point"])
    assert (c.image_size, c.down_dims, c.obs_rgb, c.route_lookahead, c.modalities) == \
        (64, (32, 64, 128), False, 2.0, ("point",))
    with pytest.raises(ValueError, match="image_sise"):
        PlannerConfig.lite().with_options(["image_sise=64"])
    with pytest.raises(ValueError, match="not a valid bool"):
        PlannerConfig.lite().with_options(["obs_rgb=maybe"])
    with pytest.raises(ValueError, match="not a valid int"):
        PlannerConfig.lite().with_options(["history=two"])
