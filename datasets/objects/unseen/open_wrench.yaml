name: open_wrench
family: metal
description: '17 mm open-end spanner: a flat bar with a heavier head at one end.'
parts:
- shape: box
  size: [0.1, 0.014, 0.005]
  density: 7850
  color: [0.6, 0.62, 0.66]
- shape: cylinder
  radius: 0.013
  length: 0.007
  pos: [0.058, 0, 0]
  density: 7850
  color: [0.6, 0.62, 0.66]
friction: 0.5
aero: {k_linear: 0.065, k_quadratic: 0.008}
tags:
- stick
