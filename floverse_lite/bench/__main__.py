"""Dispatch `python -m floverse_lite.bench NAME [args]` to floverse_lite/bench/NAME.py."""
import importlib
import pkgutil
import sys
from pathlib import Path

names = sorted(m.name for m in pkgutil.iter_modules([str(Path(__file__).parent)]) if not m.name.startswith("_"))
if len(sys.argv) < 2 or sys.argv[1] not in names:
    print(f"usage: python -m floverse_lite.bench NAME [args]; NAME is one of: {', '.join(names)}")
    sys.exit(2)
sys.exit(importlib.import_module(f"floverse_lite.bench.{sys.argv[1]}").main(sys.argv[2:]) or 0)
