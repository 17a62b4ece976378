# Table 2: initial locations of all modules in Task 2 (relative to the root module 1).
modules:
  0: {x: -0.421, y: 0.388, theta: -0.760}
  1: {x: 0.0, y: 0.0, theta: 0.0}
  2: {x: -0.110, y: -0.469, theta: 1.445}
  3: {x: 0.386, y: -0.143, theta: 0.509}
  4: {x: -0.343, y: 0.082, theta: -2.961}
  5: {x: 0.118, y: -0.472, theta: 1.700}
  6: {x: 0.215, y: 0.428, theta: -2.058}
  7: {x: -0.342, y: -0.044, theta: -1.249}
  8: {x: 0.270, y: -0.317, theta: 2.416}
