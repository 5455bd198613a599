"""Test fixtures: generated apartments (cached per session) and the bundled real house."""
import pytest

from floverse_lite.geometry.scenes import ApartmentConfig, generate_apartment
from floverse_lite.samples import REAL_HOUSE as HOUSE


@pytest.fixture(scope="session")
def apartments():
    """Eight one-storey apartments and one two-storey one."""
    out = [generate_apartment(s) for s in range(8)]
    out.append(generate_apartment(100, ApartmentConfig(storeys=2)))
    return out


@pytest.fixture(scope="session")
def house_dir():
    """data_samples/real_house: it ships with the kit, so a missing file is a failure, not a skip."""
    assert (HOUSE / "small_house_visual.glb").is_file(), f"the bundled real house is missing from {HOUSE}"
    return HOUSE


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """Two sample scenes collected with 3 episodes each (one per goal type) at 32 x 32 pixels."""
    import shutil

    from floverse_lite.data.collect import CollectConfig, collect
    from floverse_lite.samples import sample_scene_dir

    root = tmp_path_factory.mktemp("dataset")
    scenes = root / "scenes_in"
    for name in ("apartment_0003", "apartment_0012"):   # 0012 is eval by its name (collect.scene_split)
        shutil.copytree(sample_scene_dir(name), scenes / name)
    out = root / "ds"
    summary = collect(scenes, out, CollectConfig(episodes_per_scene=3, resolution=32), progress=False)
    return scenes, out, summary


@pytest.fixture(scope="session")
def cut_bundled_dataset():
    """The function below: tests that write beside a dataset (recovery, DAgger) call it on their tmp folder."""
    return _cut_bundled_dataset


def _cut_bundled_dataset(root, train_scene: str = "apartment_0003", eval_scene: str = "apartment_0012"):
    """A copy of the bundled dataset at `root` cut to one train scene and one eval scene (its dataset.json
    says so); returns `root`. Used by the recovery and DAgger tests, which write beside a dataset."""
    import json
    import shutil

    from floverse_lite.samples import SAMPLES_DIR

    src = SAMPLES_DIR / "dataset"
    meta = json.loads((src / "dataset.json").read_text())
    meta["splits"] = {train_scene: "train", eval_scene: "eval"}
    (root / "scenes").mkdir(parents=True)
    (root / "dataset.json").write_text(json.dumps(meta))
    for name in meta["splits"]:
        shutil.copytree(src / "scenes" / name, root / "scenes" / name)
    return root


@pytest.fixture(scope="session")
def refined_threediff(tmp_path_factory):
    """A planner checkpoint with a refiner inside: the bundled ThreeDiff (data_samples/threediff.pt) with the
    bundled refiner (data_samples/checkpoints/refiner.pt) stored in it (`checkpoint.with_refiner`), for the
    tests of the refiner's path through `learned_factory`, DAgger and the lock-step evaluator."""
    from floverse_lite.models.checkpoint import with_refiner
    from floverse_lite.samples import REFINER_CHECKPOINT, THREEDIFF_CHECKPOINT

    return with_refiner(THREEDIFF_CHECKPOINT, REFINER_CHECKPOINT, tmp_path_factory.mktemp("ckpt") / "threediff_refined.pt")


@pytest.fixture(scope="session")
def batch_invariant():
    """A function (n, checkpoint=None) -> bool: whether this CPU's kernels give each episode's n rows of the
    bundled planner's and refiner's U-Nets (data_samples/threediff.pt and checkpoints/refiner.pt, one torch
    thread, as the evaluator runs) the same bits alone as among two or three episodes' rows; with `checkpoint`,
    of that planner's U-Net (and its refiner's, when it holds one) instead.

    "Batch B equals one episode at a time" (records, DAgger files) holds bit for bit only on a machine where it
    does: on the one that made the kit's records it does at n = 30 and 4, while another CPU's oneDNN may pick
    another convolution for another batch size and round a row otherwise (by ~1e-7). Tests check the exact
    identity where this says True, and what holds everywhere (within fp32 rounding) otherwise.
    """
    import torch

    from floverse_lite.models.policy import PlannerPolicy
    from floverse_lite.samples import REFINER_CHECKPOINT, THREEDIFF_CHECKPOINT

    policies, known = {None: PlannerPolicy.load(THREEDIFF_CHECKPOINT, refiner=REFINER_CHECKPOINT)}, {}

    def rows_alone_equal_rows_in_a_batch(net, per_row: bool, n: int) -> bool:
        unet, steps, g = net.unet, net.diffusion.timesteps, torch.Generator().manual_seed(0)
        for G in (2, 3):
            x = torch.randn(G * n, net.diffusion.horizon, unet.input_dim, generator=g)
            cond = torch.randn(G * n if per_row else G, unet.global_cond_dim, generator=g)
            films = unet.film_table(steps, cond, per_row=per_row, groups=G if per_row else 1)
            for k in (0, len(steps) - 1):
                together = unet.forward_films(x, films[k])
                for j in range(G):
                    rows = slice(j * n, (j + 1) * n)
                    one = unet.film_table(steps, cond[rows] if per_row else cond[j:j + 1], per_row=per_row)
                    if not torch.equal(unet.forward_films(x[rows], one[k]), together[rows]):
                        return False
        return True

    def probe(n: int, checkpoint=None) -> bool:
        key = None if checkpoint is None else str(checkpoint)
        if key not in policies:
            policies[key] = PlannerPolicy.load(checkpoint)
        policy = policies[key]
        if (key, n) not in known:
            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            try:
                with torch.no_grad():
                    known[key, n] = all(rows_alone_equal_rows_in_a_batch(net, per_row, n)
                                        for net, per_row in ((policy.model, False), (policy.refiner, True))
                                        if net is not None)
            finally:
                torch.set_num_threads(threads)
        return known[key, n]

    return probe
