"""Benchmark of batched IK (TorchKinematics) against pybullet's calculateInverseKinematics.

The benchmark is :mod:`bt_manip.bench.ik` (its docstring says what it measures and how); this
script runs it: ``python benchmarks/bench_ik.py --help``.
"""

from bt_manip.bench.ik import main

if __name__ == "__main__":
    main()
