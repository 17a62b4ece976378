# Planning time against the number of modules: random trees (TOP/BOTTOM mating faces; poses drawn in a
# square that grows with the count, `spread: auto`; one helper per ten modules, at least two), routed
# with the pipelined schedule, and the same trees planned without routes (Algorithm 2's groups only).
# Two seeds per size, one for the routed 5000-module tree (about 4 to 6 minutes of planning, docs/performance.md).
# `make scaling` runs it into results/scaling/ and draws results/scaling/scaling.png.
name: scaling
run: plan
modes: [pipelined]
seeds: [0, 1]
instances:
  - name: tree
    generate: {modules: [10, 20, 50, 100, 200, 500, 1000, 2000], shape: tree, spread: auto, min_gap: 0.05,
               helpers: 2, helpers_per: 10}
  - name: tree-5000
    seeds: [0]
    generate: {modules: 5000, shape: tree, spread: auto, min_gap: 0.05, helpers: 2, helpers_per: 10}
  - name: tree-unrouted
    routes: false
    generate: {modules: [10, 20, 50, 100, 200, 500, 1000, 2000, 5000], shape: tree, spread: auto,
               min_gap: 0.05, helpers: 2, helpers_per: 10}
