name: marker
family: daily
description: Whiteboard marker with a heavier cap at one end (off-centre centre of mass).
parts:
- shape: cylinder
  radius: 0.009
  length: 0.115
  euler: [0, 90, 0]
  density: 520
  color: [0.95, 0.95, 0.95]
- shape: cylinder
  radius: 0.0095
  length: 0.03
  pos: [0.07, 0, 0]
  euler: [0, 90, 0]
  density: 950
  color: [0.1, 0.2, 0.85]
friction: 0.6
aero: {k_linear: 0.024, k_quadratic: 0.004}
tags:
- stick
