"""Benchmark of the TOPP-RA retimer: time per trajectory and duration against a 1000-gridpoint solve.

The benchmark is :mod:`bt_manip.bench.retime` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_retime.py --help``.
"""

from bt_manip.bench.retime import main

if __name__ == "__main__":
    main()
