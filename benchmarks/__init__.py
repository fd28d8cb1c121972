"""The benchmark and evaluation scripts, each run from the repository root as ``python -m benchmarks.<name>``."""
