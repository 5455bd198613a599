"""Benchmarks that print figures: `python -m floverse_lite.bench NAME [args]`.

Each NAME is a module `floverse_lite/bench/NAME.py` with a `main(argv=None)`.
Timings are on the machine you run them on; they are not unit tests.

- `astar`: A* queries across the real house at the planning resolution (§3.3);
- `collect`: collection speed, frames per second per process and episodes per minute;
- `evaluate`: memory over many episodes and the time per step of each stage of the protocol;
- `floorplan`: accuracy and speed of Algorithm A1 (§3.1, supp. A);
- `navmap`: the navigable map of the real house (supp. B);
- `planner`: one inference step of the planner, one episode at a time and B in one call;
- `refiner`: the depth-based refiner per inference step (§5.2);
- `render`: RGB-D (+ segmentation) frames per second of the simulator;
- `samplers`: the sampler grid in closed loop, fewer denoising steps and samples against the paper's preset;
- `scenes`: the apartment generator, N apartments written as scene folders;
- `stages`: one ThreeDiff inference under the §6 protocol, timed by stage;
- `unet`: one U-Net call with plain PyTorch, `torch.compile` and ONNX Runtime; the planner's load time.
"""
