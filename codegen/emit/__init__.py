"""Emitters: one shared optimisation pass (:mod:`codegen.emit.cse`) feeds one module per backend."""
