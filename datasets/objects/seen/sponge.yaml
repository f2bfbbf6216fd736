name: sponge
family: daily
description: Kitchen sponge 90 x 60 x 30 mm.
parts:
- shape: box
  size: [0.09, 0.06, 0.03]
  density: 68
  color: [0.95, 0.85, 0.2]
friction: 1.0
aero: {k_linear: 0.013, k_quadratic: 0.003}
