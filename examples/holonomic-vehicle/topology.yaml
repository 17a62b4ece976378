# Task 2 (Sec. 6.2, Fig. 13f): a holonomic vehicle, 9 modules.
# Connections recovered from the Fig. 13 caption and the stated mapping
# f = {0->1, 1->0, 2->8, 3->5, 4->4, 5->6, 6->3, 7->2, 8->7}, in target ids.
name: holonomic-vehicle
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
