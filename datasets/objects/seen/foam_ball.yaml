name: foam_ball
family: daily
description: Soft polyurethane foam ball, 70 mm.
parts:
- shape: sphere
  radius: 0.035
  density: 70
  color: [0.95, 0.55, 0.1]
friction: 0.9
aero: {k_linear: 0.012, k_quadratic: 0.003}
