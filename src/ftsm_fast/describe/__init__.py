"""describe: robot files (planar TOML, URDF, DH, robot TOML) → a validated description.

Nothing here imports the generator, the runtime or SymPy: the generator and the tools read
robots through :func:`ftsm_fast.describe.descriptions.load_spec`."""
