name: hex_nut
family: metal
description: M16 hex nut (the bore is folded into a lower effective density).
parts:
- shape: cylinder
  radius: 0.0125
  length: 0.013
  density: 5900
  color: [0.55, 0.55, 0.58]
friction: 0.5
aero: {k_linear: 0.056, k_quadratic: 0.005}
