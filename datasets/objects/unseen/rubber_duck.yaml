name: rubber_duck
family: daily
description: 'Rubber duck: ellipsoid body, spherical head set forward.'
parts:
- shape: ellipsoid
  radii: [0.035, 0.025, 0.02]
  density: 300
  color: [1.0, 0.85, 0.1]
- shape: sphere
  radius: 0.014
  pos: [0.022, 0, 0.026]
  density: 300
  color: [1.0, 0.85, 0.1]
friction: 0.9
aero: {k_linear: 0.022, k_quadratic: 0.004}
