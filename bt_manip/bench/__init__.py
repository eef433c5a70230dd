"""Benchmarks of the backend services (``bt-manip bench ...``): loaders and runners.

Benchmarks print figures; they are not timed tests.
"""
