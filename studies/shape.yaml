# Paper §4.2, Figs. 8-9 and Table 6: S2 at phi = 0.5 for
#   ellipses kappa = 1..5 (m = 1)                         -> Fig. 8a
#   super-ellipses kappa = 1, m = 1 ... 50                 -> Fig. 8b (m = 1 is the kappa 1 ellipse above)
#   regular polygons 3..6 and the disk                     -> Figs. 8c (impenetrable), 8d (penetrable)
#   the ellipse of the square's roundness, kappa = 2.283670 -> Fig. 9 (with the square)
# 17 shapes x 2 packings x 2 replicates = 68 cases.
study: shape
description: S2 of ellipses, super-ellipses, regular polygons and the disk at phi = 0.5 (paper Figs. 8-9, Table 6)
seed: 2022
box: 100.0
d_eq: 5.0
replicates: 2
packing: [impenetrable, penetrable]
phi: 0.5
shapes:
  - superellipse: {kappa: [1.0, 2.0, 3.0, 4.0, 5.0], m: 1.0}
  - superellipse: {kappa: 1.0, m: [1.5, 2.0, 5.0, 10.0, 50.0]}
  - polygon: {sides: [3, 4, 5, 6]}
  - disk: {}
  - superellipse: {kappa: 2.283670, m: 1.0}
penetrable: {tolerance: 1.0e-4}
impenetrable: {overlap: exact}
outputs:
  s2: {r_max: 25.0, dr: 0.25, method: fft, resolution: 32}
backend: auto
