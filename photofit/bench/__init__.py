"""Benchmarks that compare photofit with a peer run in the same process."""
