delay: 0.47619047619047616
measurement_noise: 0.8095238095238095
model: 0.6
perturbation: 1.0
u_noise: 1.0
u_responsiveness: 1.0
