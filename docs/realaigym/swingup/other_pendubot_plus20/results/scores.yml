delay: 0.5714285714285714
measurement_noise: 0.8571428571428571
model: 0.5619047619047619
perturbation: 0.94
u_noise: 1.0
u_responsiveness: 1.0
