"""Benchmarks: loop speed against the transport floor, LMI solve times, analysis speed."""
