name: l_bracket
family: metal
description: Steel angle bracket, two 60 x 30 x 4 mm legs at right angles; centre of mass off the part's
  middle.
parts:
- shape: box
  size: [0.06, 0.03, 0.004]
  pos: [0, 0, -0.013]
  density: 7850
  color: [0.5, 0.52, 0.55]
- shape: box
  size: [0.004, 0.03, 0.03]
  pos: [0.028, 0, 0.002]
  density: 7850
  color: [0.5, 0.52, 0.55]
friction: 0.5
aero: {k_linear: 0.06, k_quadratic: 0.008}
