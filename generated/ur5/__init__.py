"""Generated kernels of model 'ur5'."""
