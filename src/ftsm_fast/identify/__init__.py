"""identify: a built model's dynamic parameters from logs (read, filter, fit, report) and
exciting trajectories (``python -m ftsm_fast identify`` / ``excite``)."""
