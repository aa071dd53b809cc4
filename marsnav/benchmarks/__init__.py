"""Benchmarks: each prints one JSON line with ratios against a baseline measured in the same run."""
