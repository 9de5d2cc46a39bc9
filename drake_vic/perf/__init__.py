"""Benchmarks: ``drake-vic bench``, the per-system micro-benchmark, the trace replay, the
per-callback timers and the shared timing helpers. Nothing in the control loop imports this."""
