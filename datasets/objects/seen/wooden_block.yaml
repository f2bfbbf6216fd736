name: wooden_block
family: daily
description: Beech toy block, 40 mm cube.
parts:
- shape: box
  size: [0.04, 0.04, 0.04]
  density: 650
  color: [0.85, 0.65, 0.4]
friction: 0.6
aero: {k_linear: 0.05, k_quadratic: 0.006}
