# Task 3 (Sec. 6.3, Fig. 16f): an RC car that pushes heavy items, 7 modules.
# Connections recovered from the Fig. 16 caption and the stated mapping
# f = {0->2, 1->1, 2->3, 3->5, 4->7, 5->6, 6->4}, in target ids.  Targets 1 and
# 2 dock their RIGHT/LEFT faces to the root, so a helping module is needed.
name: rc-car
module_width: 0.08
modules: [0, 1, 2, 3, 4, 5, 6]
connections:
  - {a: 1, face_a: R, b: 0, face_b: L}
  - {a: 2, face_a: L, b: 0, face_b: R}
  - {a: 6, face_a: T, b: 2, face_b: B}
  - {a: 4, face_a: T, b: 1, face_b: B}
  - {a: 5, face_a: B, b: 2, face_b: T}
  - {a: 3, face_a: B, b: 1, face_b: T}
