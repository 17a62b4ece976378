# Task 1 (Sec. 6.1, Fig. 8g): a mobile vehicle with an arm, 7 modules.
# Connections recovered from the Fig. 8 caption and the stated mapping
# f = {0->1, 1->5, 2->2, 3->0, 4->6, 5->4, 6->3}, in target ids.
name: mobile-manipulator
module_width: 0.08
modules: [0, 1, 2, 3, 4, 5, 6]
connections:
  - {a: 3, face_a: BOTTOM, b: 0, face_b: LEFT}
  - {a: 1, face_a: BOTTOM, b: 0, face_b: RIGHT}
  - {a: 2, face_a: BOTTOM, b: 0, face_b: TOP}
  - {a: 4, face_a: TOP, b: 0, face_b: BOTTOM}
  - {a: 5, face_a: TOP, b: 4, face_b: BOTTOM}
  - {a: 6, face_a: TOP, b: 5, face_b: BOTTOM}
