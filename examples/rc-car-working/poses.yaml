# Table 3: initial locations of all modules in Task 3 (relative to the root module 2).
# The paper gives no pose for its one helping module (Fig. 17 shows it as an
# unlabelled blue block); we park it 0.55 m in front of the root, facing it,
# clear of every module.
modules:
  1: {x: 0.070, y: 0.155, theta: -1.352}
  2: {x: 0.0, y: 0.0, theta: 0.0}
  3: {x: -0.066, y: -0.250, theta: 0.997}
  4: {x: -0.299, y: 0.170, theta: 0.811}
  5: {x: 0.311, y: 0.197, theta: -2.539}
  6: {x: 0.330, y: -0.373, theta: -2.728}
  7: {x: -0.487, y: 0.218, theta: -0.436}
helpers:
  H: {x: 0.55, y: 0.0, theta: 3.1416}
