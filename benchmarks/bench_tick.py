"""Executive tick overhead against a bare py_trees ``BehaviourTree.tick()`` on the same 50-node tree.

The benchmark is :mod:`bt_manip.bench.tick_synthetic` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_tick.py --help``.
"""

from bt_manip.bench.tick_synthetic import main

if __name__ == "__main__":
    main()
