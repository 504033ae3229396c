# A first run: finishes in well under a minute on a 2-core laptop, cluster start included.
#   python -m pipeline check studies/quickstart.yaml
#   python -m pipeline run studies/quickstart.yaml
#   python -m pipeline plot results/quickstart.zarr
study: quickstart
description: tiny demo - disks and pentagons at low phi, both packings, S2 only
seed: 2022
box: 40.0
d_eq: 5.0
replicates: 1
packing: [impenetrable, penetrable]
phi: [0.1, 0.3]
shapes:
  - disk: {}
  - polygon: {sides: 5}
penetrable: {tolerance: 1.0e-3}
outputs:
  s2: {r_max: 10.0, dr: 0.5, resolution: 16}
  psi6: false
backend: auto
