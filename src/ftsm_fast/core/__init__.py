"""core: what every layer of the runtime stands on: the one reader of numbers and TOML, a model
folder's verified manifest, the registry's typed view, the loader, gains, the step kernels
(py_call, the controller object), the scenarios' values and the output rules."""
