"""Committed output of `python -m codegen build` (ftsm_fast.generated)."""
