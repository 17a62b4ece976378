# Task 1 (Sec. 6.1, Fig. 8g) with its working pose: the mobile manipulator of
# examples/mobile-manipulator, assembled flat as there, then its arm raised.
# Module 4 (on the root's BOTTOM) turns its body a quarter turn on its TILT, so
# that 5 and 6 stand upright on it; 5 leans 6, the gripper, 45 deg forward
# over the vehicle.  `smores validate` reports the posture's statics and
# `smores plan ... --deploy` plans the motion to it (docs/joints.md).
name: mobile-manipulator-working
module_width: 0.08
modules: [0, 1, 2, 3, 4, 5, 6]
connections:
  - {a: 3, face_a: BOTTOM, b: 0, face_b: LEFT}
  - {a: 1, face_a: BOTTOM, b: 0, face_b: RIGHT}
  - {a: 2, face_a: BOTTOM, b: 0, face_b: TOP}
  - {a: 4, face_a: TOP, b: 0, face_b: BOTTOM}
  - {a: 5, face_a: TOP, b: 4, face_b: BOTTOM}
  - {a: 6, face_a: TOP, b: 5, face_b: BOTTOM}
joints:                       # radians; omitted joints are 0
  4: {tilt: 1.5708}           # the arm up
  5: {tilt: 0.7854}           # the gripper 45 deg forward
