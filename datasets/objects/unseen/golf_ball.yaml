name: golf_ball
family: daily
description: 'Golf ball, 43 mm, 46 g: heavy for its size.'
parts:
- shape: sphere
  radius: 0.0214
  density: 1120
  color: [0.97, 0.97, 0.97]
friction: 0.5
aero: {k_linear: 0.03, k_quadratic: 0.003}
