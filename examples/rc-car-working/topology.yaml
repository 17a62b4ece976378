# Task 3 (Sec. 6.3, Fig. 16f) with a working pose "ready to drive": the RC car
# of examples/rc-car, assembled flat as there, then its two front modules (3
# on 1's TOP, 5 on 2's TOP) raised 45 deg off the floor on 1's and 2's TILT, a
# pusher held clear of the ground, so that the car drives on the wheels of the
# other five.  `smores plan ... --deploy` plans the motion (docs/joints.md).
# 2 dock their RIGHT/LEFT faces to the root, so a helping module is needed.
name: rc-car-working
module_width: 0.08
modules: [0, 1, 2, 3, 4, 5, 6]
connections:
  - {a: 1, face_a: R, b: 0, face_b: L}
  - {a: 2, face_a: L, b: 0, face_b: R}
  - {a: 6, face_a: T, b: 2, face_b: B}
  - {a: 4, face_a: T, b: 1, face_b: B}
  - {a: 5, face_a: B, b: 2, face_b: T}
  - {a: 3, face_a: B, b: 1, face_b: T}
joints:                       # radians; omitted joints are 0
  1: {tilt: 0.7854}           # the front modules up 45 deg
  2: {tilt: 0.7854}
