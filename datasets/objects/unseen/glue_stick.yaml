name: glue_stick
family: daily
description: 'Glue stick: a cylinder with its cap.'
parts:
- shape: cylinder
  radius: 0.011
  length: 0.08
  euler: [0, 90, 0]
  density: 700
  color: [0.2, 0.5, 0.9]
- shape: cylinder
  radius: 0.0115
  length: 0.02
  pos: [-0.048, 0, 0]
  euler: [0, 90, 0]
  density: 600
  color: [0.9, 0.9, 0.2]
friction: 0.6
aero: {k_linear: 0.03, k_quadratic: 0.004}
tags:
- stick
