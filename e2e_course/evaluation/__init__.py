"""Scoring drivers: per-episode metrics, the benchmark suite of levels, intervals and paired
comparisons (notebook 04)."""
