"""Benchmarks: speed and accuracy figures, printed (not timed tests). `make bench` runs all."""
