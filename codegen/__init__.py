"""ftsm-fast code generator: describe (spec) → derive (model, laws) → emit (emit/)."""
