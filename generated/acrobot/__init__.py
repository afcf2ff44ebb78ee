"""Generated kernels of model 'acrobot'."""
