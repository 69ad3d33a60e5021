"""Scalar statistics of a trace: written into ``metrics/`` by a run, recomputed by ``empc check``.

Each function takes only trace datasets, so a metric is always recomputable (docs/trace-format.md).
"""
