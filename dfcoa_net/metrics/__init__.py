"""Metrics: the paper's figures (``core``, ``risk``), a run's ``metrics.json`` (``run``) and the
per-fault figures (``faults``). Pure: arrays in, numbers out (docs/design.md section 7)."""
