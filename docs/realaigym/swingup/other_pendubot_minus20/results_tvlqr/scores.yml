delay: 0.42857142857142855
measurement_noise: 0.8571428571428571
model: 0.6523809523809524
perturbation: 1.0
u_noise: 1.0
u_responsiveness: 1.0
