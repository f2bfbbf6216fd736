name: hinge
family: metal
description: 'Door hinge: two aluminium leaves and a steel knuckle pin, so the mass sits toward the pin.'
parts:
- shape: box
  size: [0.025, 0.05, 0.003]
  pos: [-0.016, 0, 0]
  density: 2700
  color: [0.7, 0.7, 0.72]
- shape: box
  size: [0.025, 0.05, 0.003]
  pos: [0.016, 0, 0]
  density: 2700
  color: [0.7, 0.7, 0.72]
- shape: cylinder
  radius: 0.004
  length: 0.05
  pos: [0, 0, 0.002]
  euler: [90, 0, 0]
  density: 7850
  color: [0.4, 0.4, 0.42]
friction: 0.5
aero: {k_linear: 0.052, k_quadratic: 0.006}
