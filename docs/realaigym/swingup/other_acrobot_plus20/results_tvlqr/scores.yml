delay: 0.9047619047619048
measurement_noise: 0.3333333333333333
model: 0.3238095238095238
perturbation: 0.64
u_noise: 1.0
u_responsiveness: 1.0
