delay: 0.8095238095238095
measurement_noise: 0.38095238095238093
model: 0.32857142857142857
perturbation: 0.46
u_noise: 1.0
u_responsiveness: 1.0
