"""Generated kernels of model 'fr3'."""
