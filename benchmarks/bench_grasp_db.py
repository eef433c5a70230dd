"""Database planner vs cluster planner on the shipped scenes' known objects, randomised.

The benchmark is :mod:`bt_manip.bench.grasp_db` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_grasp_db.py --help``.
"""

from bt_manip.bench.grasp_db import main

if __name__ == "__main__":
    raise SystemExit(main())
