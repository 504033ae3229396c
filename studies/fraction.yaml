# Paper §4.1, Fig. 7: S2 of super-ellipses (a/b = 1, m = 2) from phi = 0.1 to 0.8,
# impenetrable (DEM) against penetrable (Boolean model). 32 cases.
study: fraction
description: S2 of super-ellipses kappa 1, m 2 for phi = 0.1 ... 0.8, both packings (paper Fig. 7)
seed: 2022
box: 100.0
d_eq: 5.0
replicates: 2
packing: [impenetrable, penetrable]
phi: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
shapes:
  - superellipse: {kappa: 1.0, m: 2.0}
penetrable: {tolerance: 1.0e-4}
impenetrable: {overlap: exact}
outputs:
  s2: {r_max: 25.0, dr: 0.25, method: fft, resolution: 32}
backend: auto
