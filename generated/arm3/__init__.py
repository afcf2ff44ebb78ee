"""Generated kernels of model 'arm3'."""
