name: mallet
family: metal
description: 'Small machinist''s mallet: aluminium handle, steel head; its centre of mass sits near the
  head.'
parts:
- shape: cylinder
  radius: 0.006
  length: 0.11
  euler: [0, 90, 0]
  density: 2700
  color: [0.75, 0.75, 0.78]
- shape: cylinder
  radius: 0.012
  length: 0.03
  pos: [0.064, 0, 0.006]
  euler: [90, 0, 0]
  density: 7850
  color: [0.35, 0.35, 0.38]
friction: 0.6
aero: {k_linear: 0.07, k_quadratic: 0.008}
tags:
- stick
