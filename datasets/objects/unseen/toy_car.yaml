name: toy_car
family: daily
description: 'Plastic toy car: a body on four wheels.'
parts:
- shape: box
  size: [0.07, 0.032, 0.018]
  pos: [0, 0, 0.004]
  density: 650
  color: [0.85, 0.1, 0.1]
- shape: cylinder
  radius: 0.008
  length: 0.006
  pos: [-0.024, -0.018, -0.006]
  euler: [90, 0, 0]
  density: 1100
  color: [0.1, 0.1, 0.1]
- shape: cylinder
  radius: 0.008
  length: 0.006
  pos: [-0.024, 0.018, -0.006]
  euler: [90, 0, 0]
  density: 1100
  color: [0.1, 0.1, 0.1]
- shape: cylinder
  radius: 0.008
  length: 0.006
  pos: [0.024, -0.018, -0.006]
  euler: [90, 0, 0]
  density: 1100
  color: [0.1, 0.1, 0.1]
- shape: cylinder
  radius: 0.008
  length: 0.006
  pos: [0.024, 0.018, -0.006]
  euler: [90, 0, 0]
  density: 1100
  color: [0.1, 0.1, 0.1]
friction: 0.7
aero: {k_linear: 0.035, k_quadratic: 0.005}
