"""Bad values are refused where they are given: each config and `Task` raises ValueError at construction,
naming the field, the value and what is allowed; a mistyped name is answered with the nearest one."""
import math

import numpy as np
import pytest

from floverse_lite import validate
from floverse_lite.data.collect import CollectConfig
from floverse_lite.data.episodes import EpisodeConfig
from floverse_lite.evaluation.aggregation import aggregate
from floverse_lite.evaluation.baselines import make_baseline
from floverse_lite.evaluation.protocol import ProtocolConfig
from floverse_lite.evaluation.runner import EvalConfig, evaluate
from floverse_lite.evaluation.sweeps import sweep_config
from floverse_lite.experiments.reproduction import ReproduceConfig
from floverse_lite.geometry.camera import Camera
from floverse_lite.geometry.floorplan import FloorPlanConfig
from floverse_lite.geometry.navmap import NavMapConfig
from floverse_lite.geometry.objectgoals import ObjectGoalConfig
from floverse_lite.geometry.scenes import ApartmentConfig
from floverse_lite.models.bev import BEVGrid
from floverse_lite.models.planner import PlannerConfig
from floverse_lite.train.distill import DistillConfig
from floverse_lite.models.refiner import RefinerConfig
from floverse_lite.sim.episode import Task
from floverse_lite.sim.simulator import SimConfig
from floverse_lite.train.trainer import TrainConfig

# (config class, keyword arguments, phrases the message must hold): the field, the value and what is allowed
BAD = [
    (ReproduceConfig, dict(workers=0), ["ReproduceConfig", "workers=0", ">= 1"]),
    (ReproduceConfig, dict(episodes=2.5), ["episodes=2.5", "whole numbers"]),
    (ReproduceConfig, dict(device="gpu"), ["ReproduceConfig.device", "'auto', 'cpu', 'cuda'", "'gpu'"]),
    (ProtocolConfig, dict(aggregation="average"),
     ["aggregation must be one of 'mean', 'sample', 'safest', 'seen', not 'average'"]),
    (ProtocolConfig, dict(execute=20), ["execute", "between 1 and 16", "20"]),
    (ProtocolConfig, dict(n_samples=0), ["n_samples", "at least 1", "0"]),
    (ProtocolConfig, dict(success_distance=0.0), ["success_distance", "greater than 0"]),
    (ProtocolConfig, dict(max_collisions=-1), ["max_collisions", "-1"]),
    (ProtocolConfig, dict(pose_noise_yaw=-0.1), ["pose_noise_yaw", "-0.1"]),
    (ProtocolConfig, dict(max_step_distance=math.inf), ["max_step_distance", "finite", "inf"]),
    (ProtocolConfig, dict(safety="no"), ["safety", "True or False", "'no'"]),
    (ProtocolConfig, dict(sampler="dim"), ["sampler", "'ddpm', 'ddim', 'dpm'", "did you mean 'ddim'"]),
    (ProtocolConfig, dict(denoise_steps=0), ["denoise_steps", "at least 1", "0"]),
    (ProtocolConfig, dict(denoise_steps=2.5), ["denoise_steps", "whole number", "2.5"]),
    (EvalConfig, dict(goal_types=("point", "objet")), ["goal_types", "'objet'", "did you mean 'object'?"]),
    (EvalConfig, dict(goal_types=()), ["goal_types", "empty"]),
    (EvalConfig, dict(plan="papr"), ["plan must be one of 'kit', 'paper', not 'papr'", "did you mean 'paper'?"]),
    (EvalConfig, dict(episodes_per_scene=0), ["episodes_per_scene", "0"]),
    (EvalConfig, dict(resolution=4), ["resolution", "between 8 and", "4"]),
    (EvalConfig, dict(plan_scale=0.0), ["plan_scale", "greater than 0"]),
    (EvalConfig, dict(seed=-1), ["seed", "-1"]),
    (EvalConfig, dict(protocol={"n_samples": 3}), ["protocol must be a ProtocolConfig", "dict"]),
    (CollectConfig, dict(goal_types=("pointnav",)), ["goal_types", "'pointnav'", "did you mean 'point'?"]),
    (CollectConfig, dict(eval_every=0), ["eval_every", "0"]),
    (EpisodeConfig, dict(waypoint_spacing=0.0), ["waypoint_spacing", "greater than 0"]),
    (EpisodeConfig, dict(plan_cell=0.015), ["plan_cell", "whole multiple"]),
    (TrainConfig, dict(steps=0), ["steps", "at least 1", "0"]),
    (TrainConfig, dict(batch_size=2.5), ["batch_size", "whole number", "2.5"]),
    (TrainConfig, dict(ema_decay=1.0), ["ema_decay", "less than 1"]),
    (TrainConfig, dict(dagger_path="walk"), ["dagger_path must be one of 'walked', 'none', not 'walk'",
                                             "did you mean 'walked'?"]),
    (TrainConfig, dict(refiner_standin=1.5), ["refiner_standin", "at most 1", "1.5"]),
    (TrainConfig, dict(threads=0), ["threads", "0"]),
    (TrainConfig, dict(keep_every=-1), ["keep_every", "-1"]),
    (TrainConfig, dict(eval_every=100, keep_every=150), ["keep_every", "150", "multiple of eval_every", "100"]),
    (PlannerConfig, dict(encoder="effnet"), ["encoder", "'small', 'efficientnet'", "did you mean 'efficientnet'?"]),
    (PlannerConfig, dict(plan_view="globl"), ["plan_view", "'globl'", "did you mean 'global'?"]),
    (PlannerConfig, dict(modalities=("audio",)), ["modalities", "'audio'"]),
    (PlannerConfig, dict(image_size=0), ["image_size", "0"]),
    (PlannerConfig, dict(d_model=100, attn_heads=3), ["d_model", "attn_heads"]),
    (PlannerConfig, dict(down_dims=()), ["down_dims", "empty"]),
    (PlannerConfig, dict(path_points=-2), ["path_points", "-2"]),
    (PlannerConfig, dict(distilled_steps=10), ["distilled_steps", "10"]),
    (DistillConfig, dict(denoise_steps=0), ["denoise_steps", "0"]),
    (DistillConfig, dict(held_out=0.8), ["held_out", "0.8"]),
    (DistillConfig, dict(lr=-1.0), ["lr", "greater than 0"]),
    (RefinerConfig, dict(rows=1), ["rows", "at least 2", "1"]),
    (RefinerConfig, dict(cell=-0.1), ["cell", "greater than 0"]),
    (RefinerConfig, dict(down_dims=(16, 0)), ["down_dims[1]", "0"]),
    (RefinerConfig, dict(camera={"hfov_deg": 200.0}), ["hfov_deg", "at most 179", "200"]),
    (SimConfig, dict(width=0), ["width", "0"]),
    (SimConfig, dict(far=0.01), ["far", "greater than 0.05"]),
    (SimConfig, dict(agent_top=0.05), ["agent_top", "greater than 0.1", "0.05"]),
    (Camera, dict(near=0.0), ["near", "greater than 0"]),
    (Camera, dict(agent_top=0.05), ["agent_top", "greater than 0.1"]),
    (BEVGrid, dict(cols=1), ["cols", "at least 2"]),
    (NavMapConfig, dict(resolution=0.0), ["resolution", "greater than 0"]),
    (NavMapConfig, dict(band_low=2.0, band_high=0.3), ["band_low < band_high", "band_low=2", "band_high=0.3"]),
    (NavMapConfig, dict(floor_min_normal_z=1.5), ["floor_min_normal_z", "at most 1"]),
    (FloorPlanConfig, dict(min_free_fraction=1.2), ["min_free_fraction", "at most 1", "1.2"]),
    (FloorPlanConfig, dict(resolution=0.0), ["resolution", "greater than 0"]),
    (ObjectGoalConfig, dict(sight_step=2.0), ["sight_step", "at most 1", "2"]),
    (ObjectGoalConfig, dict(max_viewpoints=0), ["max_viewpoints", "0"]),
    (ApartmentConfig, dict(appearance="vary"), ["appearance must be one of 'flat', 'varied', not 'vary'",
                                                "did you mean 'varied'?"]),
    (ApartmentConfig, dict(storeys=3), ["storeys must be one of 1, 2, not 3"]),
    (ApartmentConfig, dict(area=(150.0, 50.0)), ["area", "low <= high", "(150.0, 50.0)"]),
    (ApartmentConfig, dict(l_shape_prob=-0.1), ["l_shape_prob", "-0.1"]),
    (ApartmentConfig, dict(rooms=(4, 9.5)), ["rooms", "whole number", "9.5"]),
]


@pytest.mark.parametrize("cls,kw,phrases", BAD, ids=[f"{c.__name__}-{next(iter(k))}" for c, k, _ in BAD])
def test_configs_refuse_bad_values_at_construction(cls, kw, phrases):
    with pytest.raises(ValueError) as e:
        cls(**kw)
    for phrase in phrases:
        assert phrase in str(e.value), (phrase, str(e.value))


@pytest.mark.parametrize("cls", sorted({c for c, _, _ in BAD}, key=lambda c: c.__name__))
def test_configs_accept_their_defaults(cls):
    assert cls() == cls()


def test_presets_pass_their_own_checks():
    PlannerConfig.paper()
    NavMapConfig.paper()
    EpisodeConfig.paper()
    FloorPlanConfig.paper()
    ObjectGoalConfig.paper()
    BEVGrid.released()
    ApartmentConfig(storeys=2, appearance="varied")


def test_named_and_optioned_planner_configs_suggest_the_nearest_name():
    with pytest.raises(ValueError, match=r"planner name must be one of 'lite', 'paper', not 'lit' \(did you mean 'lite'\?\)"):
        PlannerConfig.named("lit")
    with pytest.raises(ValueError, match=r"did you mean 'image_size'\?"):
        PlannerConfig().with_options(["imag_size=64"])


FLOOR_PLAN = object()   # Task checks only that a floor plan is given; its use is the agent's


def test_task_refuses_an_unknown_goal_type_and_suggests_one():
    with pytest.raises(ValueError) as e:
        Task("pointnav", FLOOR_PLAN, np.zeros(2))
    assert str(e.value) == "goal_type must be one of 'point', 'object', 'image', not 'pointnav' (did you mean 'point'?)"


@pytest.mark.parametrize("args,kw,phrase", [
    (("point", FLOOR_PLAN), {}, "point-goal Task needs goal_xy"),
    (("point", None, np.zeros(2)), {}, "needs the level's floor_plan"),
    (("point", FLOOR_PLAN, [1.0, 2.0, 3.0]), {}, "goal_xy must be a finite world (x, y)"),
    (("point", FLOOR_PLAN, [np.nan, 2.0]), {}, "goal_xy must be a finite world (x, y)"),
    (("object", FLOOR_PLAN), {}, "object-goal Task needs a category"),
    (("image", FLOOR_PLAN), {}, "image-goal Task needs goal_image, an (H, W, 3) RGB image, not None"),
    (("image", FLOOR_PLAN), dict(goal_image=np.zeros((8, 8), np.uint8)), "not an array of shape (8, 8)"),
])
def test_task_refuses_a_goal_it_cannot_give(args, kw, phrase):
    with pytest.raises(ValueError) as e:
        Task(*args, **kw)
    assert phrase in str(e.value)


def test_task_holds_the_goal_as_a_float_world_point():
    t = Task("point", FLOOR_PLAN, [3, 4])
    assert t.goal_xy.dtype == np.float64 and t.goal_xy.tolist() == [3.0, 4.0]
    assert Task("object", FLOOR_PLAN, category="sofa").goal_xy is None


def test_unknown_agent_names_suggest_the_nearest():
    with pytest.raises(ValueError) as e:
        make_baseline("astar-plan-dept")
    msg = str(e.value)
    assert msg.startswith("unknown agent 'astar-plan-dept': did you mean 'astar-plan-depth'? Choose from 'straight'")
    assert "checkpoint file" in msg
    with pytest.raises(ValueError, match=r"unknown agent 'strait': did you mean 'straight'\?"):
        evaluate("strait", "no-scenes", "no-out")          # refused before any folder is read or made
    with pytest.raises(ValueError, match=r"unknown agent 'explorr': did you mean 'explorer'\?"):
        make_baseline("explorr")
    with pytest.raises(ValueError, match=r"did you mean 'astar-plan-depth-trust'\?"):
        make_baseline("astar-plan-depth-trusted")
    with pytest.raises(ValueError) as e:
        make_baseline("zzz")
    assert "did you mean" not in str(e.value) and "choose from 'straight'" in str(e.value)


def test_other_typed_names_suggest_the_nearest():
    with pytest.raises(ValueError, match=r"unknown aggregation 'safe': did you mean 'safest'\?"):
        aggregate(np.zeros((3, 16, 2)), "safe")
    with pytest.raises(ValueError, match=r"unknown sweep 'pose_yw': did you mean 'pose_yaw'\?"):
        sweep_config(EvalConfig(), "pose_yw", 1.0)


def test_check_choice_and_suggestions():
    assert validate.check_choice("x", "b", ("a", "b")) == "b"
    assert validate.nearest("astar-orcle", ("straight", "astar-oracle")) == "astar-oracle"
    assert validate.nearest("pointnav", ("point", "object")) == "point"          # a prefix is near too
    assert validate.nearest("xyz", ("point", "object")) is None
    assert validate.nearest("", ("point", "object")) is None and validate.nearest("p", ("point",)) is None
    assert validate.nearest(3, ("point",)) is None
    assert validate.did_you_mean("imag", ("point", "image")) == " (did you mean 'image'?)"
    with pytest.raises(ValueError, match=r"^x must be one of 1, 2, not 3$"):
        validate.check_choice("x", 3, (1, 2))
    with pytest.raises(ValueError, match=r"goal_types: unknown 'objects'; .*did you mean 'object'"):
        validate.choices("goal_types", ("point", "objects"), ("point", "object"))


def test_check_range():
    assert validate.check_range("f", 0.5, minimum=0.0, maximum=1.0) == 0.5
    assert validate.check_range("n", 3.0, minimum=1, integer=True) == 3
    assert validate.fraction("p", 1) == 1.0
    for value, kw, phrase in ((1.5, dict(maximum=1.0), "f must be at most 1, not 1.5"),
                              (0.0, dict(above=0.0), "f must be greater than 0, not 0"),
                              (math.nan, {}, "f must be a finite number, not nan"),
                              (True, {}, "f must be a finite number, not True"),
                              (2.5, dict(integer=True), "f must be a whole number, not 2.5")):
        with pytest.raises(ValueError) as e:
            validate.check_range("f", value, **kw)
        assert str(e.value) == phrase


def test_every_config_class_of_the_kit_has_a_row_above():
    """A new `...Config` dataclass gets its checks and a row in BAD, so that no config takes bad values silently."""
    import ast
    from pathlib import Path

    import floverse_lite

    found = set()
    for path in Path(floverse_lite.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and node.name.endswith("Config") and any(
                    "dataclass" in ast.unparse(d) for d in node.decorator_list):
                found.add(node.name)
    covered = {cls.__name__ for cls, _, _ in BAD}
    assert found and not found - covered, f"configs without a row in BAD: {sorted(found - covered)}"
