delay: 0.42857142857142855
measurement_noise: 0.38095238095238093
model: 0.3904761904761905
perturbation: 0.64
u_noise: 1.0
u_responsiveness: 1.0
