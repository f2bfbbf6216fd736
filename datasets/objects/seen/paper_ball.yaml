name: paper_ball
family: daily
description: Crumpled paper ball, 60 mm.
parts:
- shape: sphere
  radius: 0.03
  density: 125
  color: [0.93, 0.93, 0.9]
friction: 0.8
aero: {k_linear: 0.018, k_quadratic: 0.004}
