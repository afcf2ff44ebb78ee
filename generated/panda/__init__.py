"""Generated kernels of model 'panda'."""
