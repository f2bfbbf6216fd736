name: aluminium_tube
family: metal
description: 'Thin-walled aluminium tube 16 x 130 mm (hollow: low effective density).'
parts:
- shape: cylinder
  radius: 0.008
  length: 0.13
  euler: [0, 90, 0]
  density: 1000
  color: [0.8, 0.8, 0.84]
friction: 0.45
aero: {k_linear: 0.03, k_quadratic: 0.004}
tags:
- stick
