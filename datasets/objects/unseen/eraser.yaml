name: eraser
family: daily
description: Rubber eraser 60 x 22 x 12 mm.
parts:
- shape: box
  size: [0.06, 0.022, 0.012]
  density: 1400
  color: [0.95, 0.6, 0.7]
friction: 1.0
aero: {k_linear: 0.028, k_quadratic: 0.004}
