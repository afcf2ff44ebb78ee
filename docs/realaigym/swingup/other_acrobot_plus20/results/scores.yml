delay: 0.7142857142857143
measurement_noise: 0.3333333333333333
model: 0.4666666666666667
perturbation: 0.9
u_noise: 1.0
u_responsiveness: 1.0
