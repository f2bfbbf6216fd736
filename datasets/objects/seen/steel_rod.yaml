name: steel_rod
family: metal
description: Bright steel round bar, 10 mm x 120 mm; stick-shaped, centre of mass at its middle.
parts:
- shape: cylinder
  radius: 0.005
  length: 0.12
  euler: [0, 90, 0]
  density: 7850
  color: [0.62, 0.63, 0.66]
friction: 0.55
aero: {k_linear: 0.052, k_quadratic: 0.006}
tags:
- stick
