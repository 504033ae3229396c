# Paper §4.3, Fig. 10: S3(r1, r2, theta) of impenetrable squares at phi = 0.7 for
# theta = 0, 10 and 60 degrees, r1 and r2 from 0 to 10 in steps of 0.5. S2 is measured on
# the same packings, so the degeneracies S3(r, 0) = S3(r, r, 0) = S2(r) can be checked.
study: three_point
description: S3 maps of impenetrable squares at phi = 0.7, theta = 0, 10, 60 degrees (paper Fig. 10)
seed: 2022
box: 100.0
d_eq: 5.0
replicates: 2
packing: impenetrable
phi: 0.7
shapes:
  - polygon: {sides: 4}
impenetrable: {overlap: exact}
outputs:
  s2: {r_max: 10.0, dr: 0.5, method: fft, resolution: 32}
  s3:
    r1: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 8.5, 9.0, 9.5, 10.0]
    r2: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 8.5, 9.0, 9.5, 10.0]
    theta: [0.0, 10.0, 60.0]
    method: fft
    resolution: 32
backend: auto
