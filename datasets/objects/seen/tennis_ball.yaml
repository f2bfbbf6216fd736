name: tennis_ball
family: daily
description: Tennis ball, 66 mm, 57 g.
parts:
- shape: sphere
  radius: 0.033
  density: 380
  color: [0.8, 0.95, 0.2]
friction: 0.8
aero: {k_linear: 0.058, k_quadratic: 0.006}
