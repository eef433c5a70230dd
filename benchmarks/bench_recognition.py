"""Recognition of known objects from the point cloud, on randomised scenes of the bench's ``known`` kind.

The benchmark is :mod:`bt_manip.bench.recognition` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_recognition.py --help``.
"""

from bt_manip.bench.recognition import main

if __name__ == "__main__":
    raise SystemExit(main())
