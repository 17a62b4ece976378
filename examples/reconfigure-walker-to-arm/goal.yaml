# Sec. 6.4 (Fig. 19b, Fig. 20b): the mobile vehicle with an arm G_g, 11
# modules, in goal ids.  tau_g = Module 1 (Fig. 20).
# From the paper: the mapping f (physical -> goal) 1->1, 3->8, 9->5, 8->3,
# 2->9, 11->4, 10->2, 4->6, 6->10, 5->7, 7->11, and Table 4's docks (physical
# ids) 5 TOP-8 BOTTOM, 7 TOP-6 BOTTOM, 4 TOP-10 BOTTOM, 6 TOP-2 BOTTOM, here
# relabelled by f: 7 TOP-3 BOTTOM, 11 TOP-10 BOTTOM, 6 TOP-2 BOTTOM,
# 10 TOP-9 BOTTOM.
# Inferred: the six connections kept from the walker (initial.yaml), relabelled
# by f.  Body 1 with the side modules 3 (LEFT) and 2 (RIGHT), each carrying two
# wheel modules (4, 6 on 2; 5, 7 on 3), and the arm 8-9-10-11 on 1's BOTTOM.
# Goal depths (from 1): 2, 3, 8 at 1; 4, 5, 6, 7, 9 at 2; 10 at 3; 11 at 4,
# i.e. physical modules 4 and 5 at 2, 6 at 3, 7 at 4 as the text states.
# Algorithm 1's centre is module 1.  See README.md.
name: mobile-vehicle-with-arm
module_width: 0.08
modules: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
connections:
  # body and sides (kept: physical 8 LEFT-1 LEFT, 10 RIGHT-1 RIGHT)
  - {a: 3, face_a: LEFT, b: 1, face_b: LEFT}
  - {a: 2, face_a: RIGHT, b: 1, face_b: RIGHT}
  # wheels on the sides' TOP faces (kept: physical 9 TOP-8 TOP, 11 TOP-10 TOP)
  - {a: 5, face_a: TOP, b: 3, face_b: TOP}
  - {a: 4, face_a: TOP, b: 2, face_b: TOP}
  # wheels on the sides' BOTTOM faces (Table 4 docks: physical 5 TOP-8 BOTTOM, 4 TOP-10 BOTTOM)
  - {a: 7, face_a: TOP, b: 3, face_b: BOTTOM}
  - {a: 6, face_a: TOP, b: 2, face_b: BOTTOM}
  # arm (kept: physical 3 TOP-1 BOTTOM, 2 TOP-3 BOTTOM; Table 4 docks: physical 6 TOP-2 BOTTOM, 7 TOP-6 BOTTOM)
  - {a: 8, face_a: TOP, b: 1, face_b: BOTTOM}
  - {a: 9, face_a: TOP, b: 8, face_b: BOTTOM}
  - {a: 10, face_a: TOP, b: 9, face_b: BOTTOM}
  - {a: 11, face_a: TOP, b: 10, face_b: BOTTOM}
