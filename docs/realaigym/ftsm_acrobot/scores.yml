delay: 0.5714285714285714
measurement_noise: 0.3333333333333333
model: 0.4238095238095238
perturbation: 0.92
u_noise: 1.0
u_responsiveness: 1.0
