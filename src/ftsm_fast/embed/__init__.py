"""embed: the controller in other hosts: MuJoCo (a loop and an engine plugin), Drake, an
FMU, in-process C callers, and the MJCF a host simulates."""
