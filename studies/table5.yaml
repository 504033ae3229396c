# Paper Table 5: time to draw a penetrable packing whose measured fraction is within a
# precision e of phi = 0.8, for e = 1e-2 ... 1e-5 (N = 820 grains; the paper reports 819),
# super-ellipses a/b = 1.5, m = 1.5 and squares. The swept tolerance is a case coordinate;
# the summary's timing view reports `seconds_pack` per tolerance. Outputs are off: only the
# packing is timed.
study: table5
description: penetrable packing time against the fraction precision, phi = 0.8 (paper Table 5)
seed: 2022
box: 100.0
d_eq: 5.0
replicates: 3
packing: penetrable
phi: 0.8
shapes:
  - superellipse: {kappa: 1.5, m: 1.5}
  - polygon: {sides: 4}
penetrable: {tolerance: [1.0e-2, 1.0e-3, 1.0e-4, 1.0e-5]}
outputs:
  s2: false
  psi6: false
backend: auto
