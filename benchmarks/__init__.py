"""ftsm-fast benchmarks: ``python -m benchmarks [--quick] [--json PATH]``."""
