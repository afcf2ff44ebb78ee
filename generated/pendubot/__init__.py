"""Generated kernels of model 'pendubot'."""
