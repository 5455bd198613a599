"""Benchmarks that print figures: `python -m floverse_lite.bench NAME [args]`.

Each NAME is a module `floverse_lite/bench/NAME.py` with a `main(argv=None)`.
Timings are on the machine you run them on; they are not unit tests.
"""
