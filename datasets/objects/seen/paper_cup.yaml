name: paper_cup
family: daily
description: Paper cup 70 mm across, 80 mm tall, open at the top.
parts:
- shape: cylinder
  radius: 0.0313
  length: 0.002
  pos: [0, 0, -0.039]
  density: 560
  color: &id001 [0.92, 0.92, 0.88]
- shape: box
  size: [0.002, 0.0292, 0.08]
  pos: [0.034, 0.0, 0]
  euler: [0, 0, 0.0]
  density: 560
  color: *id001
- shape: box
  size: [0.002, 0.0292, 0.08]
  pos: [0.024, 0.024, 0]
  euler: [0, 0, 45.0]
  density: 560
  color: *id001
- shape: box
  size: [0.002, 0.0292, 0.08]
  pos: [0.0, 0.034, 0]
  euler: [0, 0, 90.0]
  density: 560
  color: *id001
- shape: box
  size: [0.002, 0.0292, 0.08]
  pos: [-0.024, 0.024, 0]
  euler: [0, 0, 135.0]
  density: 560
  color: *id001
- shape: box
  size: [0.002, 0.0292, 0.08]
  pos: [-0.034, 0.0, 0]
  euler: [0, 0, 180.0]
  density: 560
  color: *id001
- shape: box
  size: [0.002, 0.0292, 0.08]
  pos: [-0.024, -0.024, 0]
  euler: [0, 0, 225.0]
  density: 560
  color: *id001
- shape: box
  size: [0.002, 0.0292, 0.08]
  pos: [-0.0, -0.034, 0]
  euler: [0, 0, 270.0]
  density: 560
  color: *id001
- shape: box
  size: [0.002, 0.0292, 0.08]
  pos: [0.024, -0.024, 0]
  euler: [0, 0, 315.0]
  density: 560
  color: *id001
friction: 0.7
aero: {k_linear: 0.017, k_quadratic: 0.004}
