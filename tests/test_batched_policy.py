"""Per-episode states and batched sampling (issue 19 items 1-2): the precomputed reverse step is the
scheduler's, a batch of episodes samples what each would alone, episodes never share a history."""
import numpy as np
import pytest
import torch

from floverse_lite.geometry.floorplan import FloorPlan
from floverse_lite.models.policy import PlannerPolicy, Task
from floverse_lite.models.unet import ConditionalUnet1D
from floverse_lite.samples import REFINER_CHECKPOINT, SAMPLES_DIR, THREEDIFF_CHECKPOINT


def _scheduler_sample(diff, model_fn, cond, n, g):
    """The reverse process as written before the precomputed step: `DDPMScheduler.step` at every step."""
    sched = diff.scheduler
    sched.set_timesteps(diff.num_steps)
    x = torch.randn((n, diff.horizon, diff.action_dim), generator=g)
    for k in sched.timesteps:
        eps = model_fn(x, torch.tensor(int(k), dtype=torch.long), cond)
        x = sched.step(eps, int(k), x, generator=g).prev_sample
    return x


@pytest.fixture(autouse=True)
def one_thread():
    """The evaluator samples with one torch thread (`evaluation.learned`); bit-for-bit equality on one machine is
    its claim. With more threads a convolution may split its reductions by batch shape and round otherwise."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def policy():
    """The bundled ThreeDiff with the bundled refiner (its samples refined when `refine` is on)."""
    return PlannerPolicy.load(THREEDIFF_CHECKPOINT, refiner=REFINER_CHECKPOINT)


@pytest.fixture(scope="module")
def plan():
    return FloorPlan.load(SAMPLES_DIR / "dataset" / "scenes" / "apartment_0000" / "floorplan_0.png")


def _frames(seed, k):
    rng = np.random.default_rng(seed)
    return [(rng.integers(0, 255, (96, 96, 3), dtype=np.uint8), rng.uniform(0.3, 5.0, (96, 96)).astype(np.float32))
            for _ in range(k)]


def test_precomputed_step_and_film_table_are_the_schedulers_bit_for_bit(policy):
    """The precomputed reverse step is the scheduler's bit for bit: both call the U-Net the same way on the same
    shapes, and the step is the same element-wise fp32 arithmetic in the same order, no reduction. The FiLM table
    (a batched one-row product, `ConditionalUnet1D.film_table`) gives `forward`'s numbers bit for bit where BLAS
    evaluates it as a single row, as on the machine that made the kit; elsewhere within fp32 rounding."""
    torch.manual_seed(0)
    with torch.no_grad():
        for net, cond, per_row in ((policy.model, torch.randn(1, 256), False),
                                   (policy.refiner, torch.randn(7, policy.refiner.cond_dim), True)):
            ref = _scheduler_sample(net.diffusion, net.unet, cond, 7, torch.Generator().manual_seed(3))
            assert torch.equal(net.diffusion.sample(net.unet, cond, 7, torch.Generator().manual_seed(3)), ref)
            films = net.unet.film_table(net.diffusion.timesteps, cond, per_row=per_row)
            fast = net.diffusion.sample_groups(lambda x, i: net.unet.forward_films(x, films[i]), 7,
                                               [torch.Generator().manual_seed(3)])
            torch.testing.assert_close(fast, ref, rtol=1e-5, atol=1e-5)       # normalised actions in [-1, 1]


def test_film_groups_apply_each_condition_to_its_own_rows():
    """Bit for bit on the machine that made the kit; the FiLM table's batched one-row product and the batch of
    12 rows against 4 may round otherwise on another CPU, so compared within fp32 rounding of the outputs."""
    torch.manual_seed(1)
    net = ConditionalUnet1D(2, 8, (8, 16), n_groups=4, blocks=2).eval()
    cond, x = torch.randn(3, 8), torch.randn(12, 16, 2)
    with torch.no_grad():
        films = net.film_table(torch.tensor([4, 2]), cond)
        out = net.forward_films(x, films[1])
        for g in range(3):
            alone = net(x[4 * g:4 * g + 4], torch.tensor(2), cond[g:g + 1])
            torch.testing.assert_close(out[4 * g:4 * g + 4], alone, rtol=1e-5, atol=1e-5 * float(alone.abs().max()))
        with pytest.raises(ValueError, match="FiLM groups"):
            net.forward_films(x[:10], films[0])


@pytest.mark.parametrize("N", [30, 6])
def test_an_episodes_samples_do_not_depend_on_its_batch_mates(policy, plan, N, batch_invariant):
    """Bit for bit where this CPU's U-Net kernels round an episode's rows alone as in a batch (`batch_invariant`:
    on the machine that made the kit at the protocol's 30 samples, not at 6 or 8, ~1e-7 there); otherwise
    within 1e-5 m, fp32 rounding of trajectories of a few metres."""
    same = np.testing.assert_array_equal if batch_invariant(N) else (
        lambda a, b: np.testing.assert_allclose(a, b, rtol=0, atol=1e-5))
    goal = plan.pixel_to_world(np.array(plan.image.shape) / 2)
    tasks = [Task("point", plan, goal), Task("point", plan, goal + [0.5, -0.3]),
             Task("image", plan, None, None, _frames(9, 1)[0][0])]
    poses = [np.array([goal[0] - 2.0, goal[1], 0.0]), np.array([goal[0] - 1.0, goal[1] + 0.5, 1.0]),
             np.array([goal[0], goal[1] - 1.0, -2.0])]
    frames = [_frames(10 + b, 2) for b in range(3)]
    for refine in (True, False):
        # alone: each episode by itself, two steps (so the history is used)
        alone = []
        for b in range(3):
            st, g = policy.reset(tasks[b]), torch.Generator().manual_seed(100 + b)
            alone.append([policy.sample(st, *frames[b][i], poses[b], N, g, refine=refine) for i in range(2)])
        # together, the three in one batch, then episodes 2 and 0 with a new mate in place of episode 1
        states = [policy.reset(t) for t in tasks]
        gens = [torch.Generator().manual_seed(100 + b) for b in range(3)]
        first = policy.sample_batch(states, [(*frames[b][0], poses[b]) for b in range(3)], N, gens, refine)
        mate = policy.reset(Task("point", plan, goal - [1.0, 0.0]))
        second = policy.sample_batch([states[2], mate, states[0]],
                                     [(*frames[2][1], poses[2]), (*frames[1][1], poses[1]), (*frames[0][1], poses[0])],
                                     N, [gens[2], torch.Generator().manual_seed(5), gens[0]], refine)
        for b in range(3):
            same(first[b], alone[b][0])
        same(second[0], alone[2][1])
        same(second[2], alone[0][1])
        assert not np.array_equal(first[0], first[1])


def test_episode_states_never_share_a_history(policy, plan):
    goal = plan.pixel_to_world(np.array(plan.image.shape) / 2)
    a, b = policy.reset(Task("point", plan, goal)), policy.reset(Task("point", plan, goal))
    (rgb, depth), = _frames(3, 1)
    pose = np.array([goal[0] - 2.0, goal[1], 0.0])
    policy.sample(a, rgb, depth, pose, 2, torch.Generator().manual_seed(0))
    assert len(a.frames) == 1 and len(b.frames) == 0 and b.depth is None
    with pytest.raises(ValueError, match="same episode state twice"):
        policy.sample_batch([a, a], [(rgb, depth, pose)] * 2, 2, [torch.Generator(), torch.Generator()])
    with pytest.raises(RuntimeError, match="sample"):
        policy.sdf(b)
    assert policy.sdf(a).values.shape == tuple(policy.refiner.grid.shape)


def _episodes(policy, plan, B):
    goal = plan.pixel_to_world(np.array(plan.image.shape) / 2)
    states = [policy.reset(Task("point", plan, goal + [0.3 * b, -0.2 * b])) for b in range(B)]
    frames = [(*f, np.array([goal[0] - 1.5 + 0.2 * b, goal[1], 0.3 * b])) for b, f in enumerate(_frames(20, B))]
    return states, frames


def test_conditions_are_a_pure_function_of_states_and_frames(policy, plan):
    """Building the conditions changes no state (`observe` does); twice gives the same numbers."""
    states, frames = _episodes(policy, plan, 3)
    policy.sample_batch(states, frames, 2, [torch.Generator().manual_seed(b) for b in range(3)])   # one frame kept
    before = [(len(s.frames), len(s.poses), len(s.walked), s.depth) for s in states]
    a, fa = policy.conditions(states, frames)
    b, _ = policy.conditions(states, frames)
    assert torch.equal(a, b) and a.shape == (3, policy.config.cond_dim) and len(fa) == 3
    assert [(len(s.frames), len(s.poses), len(s.walked), s.depth) for s in states] == before
    policy.observe(states[0], fa[0], frames[0][2], frames[0][1])
    assert len(states[0].frames) == min(2, policy.config.history) and len(states[0].walked) == 2


def test_batched_conditions_equal_each_episode_alone(policy, plan, monkeypatch):
    """B conditions built in one pass equal each built alone: bit for bit on one machine (every row is computed
    as it is alone, `models.rowwise`), and within fp32 rounding of the ordinary batched layers."""
    import contextlib

    from floverse_lite.models import policy as policy_module

    states, frames = _episodes(policy, plan, 5)
    together, _ = policy.conditions(states, frames)
    alone = torch.cat([policy.conditions([s], [f])[0] for s, f in zip(states, frames)])
    assert torch.equal(together, alone)
    monkeypatch.setattr(policy_module, "rows_alone", lambda m: contextlib.nullcontext(m))
    plain, _ = policy.conditions(states, frames)                   # one many-row product per layer, oneDNN convs
    torch.testing.assert_close(plain, together)                    # fp32 tolerances (rtol 1.3e-6, atol 1e-5)


def test_the_policy_keeps_no_episode(policy, plan):
    assert not any(isinstance(v, type(policy.reset(Task("point", plan, np.zeros(2))))) for v in vars(policy).values())
    with pytest.raises(TypeError):
        policy.sample(*_frames(1, 1)[0], np.zeros(3), 2, torch.Generator())      # no state given
