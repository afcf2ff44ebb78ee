delay: 0.5238095238095238
measurement_noise: 0.8571428571428571
model: 0.5476190476190477
perturbation: 0.94
u_noise: 1.0
u_responsiveness: 1.0
