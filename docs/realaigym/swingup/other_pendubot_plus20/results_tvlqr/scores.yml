delay: 0.5714285714285714
measurement_noise: 0.8571428571428571
model: 0.6190476190476191
perturbation: 0.98
u_noise: 1.0
u_responsiveness: 1.0
