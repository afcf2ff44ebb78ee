delay: 0.9047619047619048
measurement_noise: 0.42857142857142855
model: 0.3238095238095238
perturbation: 0.56
u_noise: 1.0
u_responsiveness: 1.0
