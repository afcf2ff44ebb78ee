delay: 0.42857142857142855
measurement_noise: 0.9523809523809523
model: 0.6285714285714286
perturbation: 0.6
u_noise: 1.0
u_responsiveness: 1.0
