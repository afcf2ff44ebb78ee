delay: 0.5714285714285714
measurement_noise: 0.9523809523809523
model: 0.5142857142857142
perturbation: 0.94
u_noise: 1.0
u_responsiveness: 1.0
