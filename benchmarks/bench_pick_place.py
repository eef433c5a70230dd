"""Planning time of a full pick and place in tabletop.yaml (median over seeded runs), per stage,

The benchmark is :mod:`bt_manip.bench.planning_time` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_pick_place.py --help``.
"""

from bt_manip.bench.planning_time import main

if __name__ == "__main__":
    main()
