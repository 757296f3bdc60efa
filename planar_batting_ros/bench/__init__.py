"""Benchmarks that print figures (they are not timed tests).

Run one as ``python -m planar_batting_ros.bench.<name>``.
"""
