# Sec. 6.4 (Fig. 19a, Fig. 20a): the walker G_i, 11 modules; its ids are the
# physical ids of Table 4 and of the mapping f.  tau_i = Module 1 (Fig. 20).
# From the paper (Table 4's undocks, in physical ids): 5 TOP-4 TOP,
# 7 TOP-6 TOP, 4 LEFT-2 LEFT, 6 RIGHT-2 RIGHT, i.e. hip 2 with the legs 4-5
# (LEFT) and 6-7 (RIGHT).
# Inferred (Fig. 20 is not in the text): the other six connections.  Hip 1
# gets the legs 8-9 (LEFT) and 10-11 (RIGHT) with the same faces as hip 2's,
# and module 3 joins the hips as 1 BOTTOM-3 TOP, 3 BOTTOM-2 TOP (the TOP-to-
# BOTTOM chain of Table 4's docks).  Forced by the goal depths: 2 is not
# joined to 1, and 8 and 10 are joined to 1 with their BOTTOM faces free.
# See README.md.  Algorithm 1's centre is module 3, not 1: no reconstruction
# consistent with Table 4 and the stated depths can make 1 the centre.
name: walker
module_width: 0.08
modules: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
connections:
  # body: hip 1 - spine 3 - hip 2 (inferred)
  - {a: 3, face_a: TOP, b: 1, face_b: BOTTOM}
  - {a: 2, face_a: TOP, b: 3, face_b: BOTTOM}
  # legs of hip 2 (Table 4, undocked)
  - {a: 4, face_a: LEFT, b: 2, face_b: LEFT}
  - {a: 5, face_a: TOP, b: 4, face_b: TOP}
  - {a: 6, face_a: RIGHT, b: 2, face_b: RIGHT}
  - {a: 7, face_a: TOP, b: 6, face_b: TOP}
  # legs of hip 1 (inferred, like hip 2's; kept in the goal)
  - {a: 8, face_a: LEFT, b: 1, face_b: LEFT}
  - {a: 9, face_a: TOP, b: 8, face_b: TOP}
  - {a: 10, face_a: RIGHT, b: 1, face_b: RIGHT}
  - {a: 11, face_a: TOP, b: 10, face_b: TOP}
