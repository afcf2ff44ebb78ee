delay: 0.9047619047619048
measurement_noise: 0.38095238095238093
model: 0.3142857142857143
perturbation: 0.48
u_noise: 1.0
u_responsiveness: 1.0
