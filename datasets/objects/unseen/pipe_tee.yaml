name: pipe_tee
family: metal
description: Galvanised pipe tee, three hollow stubs.
parts:
- shape: cylinder
  radius: 0.011
  length: 0.06
  euler: [0, 90, 0]
  density: 3000
  color: [0.55, 0.6, 0.58]
- shape: cylinder
  radius: 0.011
  length: 0.03
  pos: [0, 0.022, 0]
  euler: [90, 0, 0]
  density: 3000
  color: [0.55, 0.6, 0.58]
friction: 0.5
aero: {k_linear: 0.06, k_quadratic: 0.008}
