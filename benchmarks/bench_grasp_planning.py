"""Benchmark of the cluster grasp planner: time per plan for synthetic box and cylinder clusters.

The benchmark is :mod:`bt_manip.bench.grasp_planning` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_grasp_planning.py --help``.
"""

from bt_manip.bench.grasp_planning import main

if __name__ == "__main__":
    main()
