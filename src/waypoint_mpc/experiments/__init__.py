"""Campaigns of many runs: the study's reproduction, its figures, and the benchmarks."""
