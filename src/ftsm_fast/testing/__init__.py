"""testing: oracles the tests compare with (a NumPy reference step, Pinocchio and MuJoCo
peers of a built model). The product never imports this package."""
