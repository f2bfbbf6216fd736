name: brass_knob
family: metal
description: 'Solid brass cabinet knob: dense and compact.'
parts:
- shape: cylinder
  radius: 0.01
  length: 0.022
  pos: [0, 0, -0.008]
  density: 8500
  color: [0.8, 0.65, 0.25]
- shape: sphere
  radius: 0.013
  pos: [0, 0, 0.012]
  density: 8500
  color: [0.8, 0.65, 0.25]
friction: 0.45
aero: {k_linear: 0.08, k_quadratic: 0.006}
