delay: 0.47619047619047616
measurement_noise: 0.9523809523809523
model: 0.5714285714285714
perturbation: 0.98
u_noise: 1.0
u_responsiveness: 1.0
