delay: 0.5714285714285714
measurement_noise: 0.9047619047619048
model: 0.6666666666666666
perturbation: 1.0
u_noise: 1.0
u_responsiveness: 1.0
