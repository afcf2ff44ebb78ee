delay: 0.5238095238095238
measurement_noise: 0.9047619047619048
model: 0.6142857142857143
perturbation: 0.96
u_noise: 1.0
u_responsiveness: 1.0
