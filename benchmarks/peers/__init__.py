"""Peer implementations of the same model for benchmarks/run.py (not used by the package)."""
