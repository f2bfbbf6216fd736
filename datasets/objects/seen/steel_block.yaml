name: steel_block
family: metal
description: Machined steel block 35 x 25 x 25 mm, the heaviest seen item.
parts:
- shape: box
  size: [0.035, 0.025, 0.025]
  density: 7850
  color: [0.4, 0.42, 0.45]
friction: 0.5
aero: {k_linear: 0.085, k_quadratic: 0.01}
