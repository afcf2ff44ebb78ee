# DFKI's design C.1 model 1.1 (BSD-3) with m1, m2, I1, I2 scaled by 0.8: a design no entry was tuned on
I1: 0.025509759673210494
I2: 0.04069587850245806
Ir: 0.0
b1: 0.0
b2: 0.0
cf1: 0.0
cf2: 0.0
g: 9.81
gr: 6.0
l1: 0.2
l2: 0.3
m1: 0.41876818418482165
m2: 0.500454178733955
r1: 0.2
r2: 0.25569305436052964
tl1: 10.0
tl2: 10.0
