"""The tests, one folder per layer of the code (docs/architecture.md)."""
