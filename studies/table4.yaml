# Paper Table 4: the configuration whose one-point correlation is timed on CPU and GPU
# (impenetrable regular pentagons, phi = 0.5, box 100, d_eq 5: N = round(0.5 box^2 / A) = 255;
# the paper reports 254). The run stores the packing (poses, measured phi, packing time);
# the S1 timings for 1e5, 1e6 and 1e7 points are the job of `python -m pipeline bench`
# (pipeline.bench; benchmarks/gpu_smoke.py meanwhile) on this configuration.
study: table4
description: impenetrable pentagons at phi = 0.5, the configuration of the S1 timings (paper Table 4)
seed: 2022
box: 100.0
d_eq: 5.0
replicates: 1
packing: impenetrable
phi: 0.5
shapes:
  - polygon: {sides: 5}
impenetrable: {overlap: exact}
outputs:
  s2: false
  psi6: true
backend: auto
