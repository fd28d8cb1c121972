"""What the benchmark scripts share, and the only thing they import from ``benchmarks``: the
results harness, generated inputs, Aloe, the knock-outs and the held-out sets. A script never
imports another script, nor ``tests/``."""
