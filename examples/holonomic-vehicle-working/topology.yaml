# Task 2 (Sec. 6.2, Fig. 13f) with a working pose "ready to drive": the
# holonomic vehicle of examples/holonomic-vehicle, assembled flat as there,
# then stood up on its four wheel modules.  Each arm module (1, 2, 3, 4, on the
# root's faces by their TOP) turns its body a quarter turn down on its TILT and
# each wheel module (5, 6, 7, 8, on an arm's BOTTOM) turns back a quarter turn
# on its own, so that it stands upright on its wheels (LEFT and RIGHT faces) at
# the foot of a vertical leg, driving radially (5 and 7 along y, 6 and 8 along
# x); the root and arms are off the floor.  `smores plan ... --deploy` plans the motion
# (docs/joints.md).
name: holonomic-vehicle-working
module_width: 0.08
modules: [0, 1, 2, 3, 4, 5, 6, 7, 8]
connections:
  - {a: 1, face_a: T, b: 0, face_b: L}
  - {a: 3, face_a: T, b: 0, face_b: R}
  - {a: 4, face_a: T, b: 0, face_b: B}
  - {a: 2, face_a: T, b: 0, face_b: T}
  - {a: 6, face_a: T, b: 2, face_b: B}
  - {a: 7, face_a: T, b: 3, face_b: B}
  - {a: 8, face_a: T, b: 4, face_b: B}
  - {a: 5, face_a: T, b: 1, face_b: B}
joints:                       # radians; omitted joints are 0
  1: {tilt: -1.5708}          # the legs down
  2: {tilt: -1.5708}
  3: {tilt: -1.5708}
  4: {tilt: -1.5708}
  5: {tilt: 1.5708}           # the wheel modules upright on their wheels
  6: {tilt: 1.5708}
  7: {tilt: 1.5708}
  8: {tilt: 1.5708}
