"""Benchmark: Panda configurations checked per second by the planning scene, in a cluttered scene.

The benchmark is :mod:`bt_manip.bench.collision` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_collision.py --help``.
"""

from bt_manip.bench.collision import main

if __name__ == "__main__":
    main()
