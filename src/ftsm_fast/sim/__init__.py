"""sim: the closed loop (integrators, controller rate, realism, failures), runs of the
scenarios and what is measured on them (metrics, records, figures)."""
