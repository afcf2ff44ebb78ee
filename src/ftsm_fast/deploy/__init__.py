"""deploy: the controller on a real arm over the Franka protocol (the 1 kHz loop, its guard
and log, the lockstep simulator, the report)."""
