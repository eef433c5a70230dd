"""Benchmark: the time to feasibility-test grasp candidates (FeasibilityTester.test_grasps).

The benchmark is :mod:`bt_manip.bench.feasibility` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_feasibility.py --help``.
"""

from bt_manip.bench.feasibility import main

if __name__ == "__main__":
    main()
