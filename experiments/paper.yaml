# Sec. 6 of Liu, Lin, Kim, Yim (2022): the three tasks, simulated, with the paper's and the pipelined
# schedule.  Each task from its table's initial poses (seed 0 only seeds the simulation) and from two
# more random initial settings (seeds 1 and 2), as the paper's Figs. 10, 15 and 18 show in simulation.
# `make experiments` runs it into results/paper/ (3 tasks x 3 settings x 2 schedules = 18 simulations).
name: paper
run: simulate
modes: [paper, pipelined]
noise: [{pose: 0.0, heading: 0.0}]
max_time: 900
instances:
  - name: mobile-manipulator
    topology: ../examples/mobile-manipulator/topology.yaml
    poses: ../examples/mobile-manipulator/poses.yaml        # Table 1
    seeds: [0]
  - name: mobile-manipulator-random
    topology: ../examples/mobile-manipulator/topology.yaml
    generate_poses: {spread: 0.9, min_gap: 0.05, helpers: 0}
    seeds: [1, 2]
  - name: holonomic-vehicle
    topology: ../examples/holonomic-vehicle/topology.yaml
    poses: ../examples/holonomic-vehicle/poses.yaml         # Table 2
    seeds: [0]
  - name: holonomic-vehicle-random
    topology: ../examples/holonomic-vehicle/topology.yaml
    generate_poses: {spread: 0.9, min_gap: 0.05, helpers: 0}
    seeds: [1, 2]
  - name: rc-car
    topology: ../examples/rc-car/topology.yaml
    poses: ../examples/rc-car/poses.yaml                    # Table 3 and its helper
    seeds: [0]
  - name: rc-car-random
    topology: ../examples/rc-car/topology.yaml
    generate_poses: {spread: 0.9, min_gap: 0.05, helpers: 1}  # LEFT/RIGHT docks need a helper
    seeds: [1, 2]
