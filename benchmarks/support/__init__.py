"""Shared pieces of the benchmarks (not a benchmark: `.ci/run` runs only `benchmarks/*.py`)."""
