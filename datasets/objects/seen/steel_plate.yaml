name: steel_plate
family: metal
description: Flat steel plate 70 x 40 x 6 mm.
parts:
- shape: box
  size: [0.07, 0.04, 0.006]
  density: 7850
  color: [0.45, 0.47, 0.5]
friction: 0.5
aero: {k_linear: 0.068, k_quadratic: 0.008}
