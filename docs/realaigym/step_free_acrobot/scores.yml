delay: 0.0
measurement_noise: 0.0
model: 0.009523809523809525
perturbation: 0.0
u_noise: 0.0
u_responsiveness: 0.0
