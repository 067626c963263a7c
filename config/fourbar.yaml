# Parallel-guiding four-bar: a platform on two rigid legs, each leg with a right-circular
# hinge (the paper's: r 0.5 mm, t 0.05 mm) at both ends, 8 mm apart. A sideways force
# translates the platform with stiffness ~ 4 k_theta / L^2 (k_theta: a hinge's rotational
# stiffness, L: distance between a leg's hinges) and, through the legs' axial compliance, a
# small parasitic tilt. The test suite checks both against the closed-form chain of hinge
# compliances. Coordinates in m.
name: parallel_fourbar
description: Parallel-guiding four-bar of four right-circular hinges (analytic test case).
material: aluminium
plate_thickness: 0.5e-3
plane: stress
hinge_method: default
segments: 4
mass_model: consistent

bodies:
  - {name: base, grounded: true,
     outline: [[-6e-3, 0.0], [6e-3, 0.0], [6e-3, 1e-3], [-6e-3, 1e-3]]}
  - {name: leg_l, outline: [[-5.6e-3, 2e-3], [-4.4e-3, 2e-3], [-4.4e-3, 9e-3], [-5.6e-3, 9e-3]]}
  - {name: leg_r, outline: [[4.4e-3, 2e-3], [5.6e-3, 2e-3], [5.6e-3, 9e-3], [4.4e-3, 9e-3]]}
  - {name: platform, outline: [[-6e-3, 10e-3], [6e-3, 10e-3], [6e-3, 11e-3], [-6e-3, 11e-3]]}

hinges:
  - {name: foot_l, type: right_circular, radius: 0.5e-3, thickness: 0.05e-3,
     position: [-5e-3, 1.5e-3], direction: [0, 1], bodies: [base, leg_l]}
  - {name: head_l, type: right_circular, radius: 0.5e-3, thickness: 0.05e-3,
     position: [-5e-3, 9.5e-3], direction: [0, 1], bodies: [leg_l, platform]}
  - {name: foot_r, type: right_circular, radius: 0.5e-3, thickness: 0.05e-3,
     position: [5e-3, 1.5e-3], direction: [0, 1], bodies: [base, leg_r]}
  - {name: head_r, type: right_circular, radius: 0.5e-3, thickness: 0.05e-3,
     position: [5e-3, 9.5e-3], direction: [0, 1], bodies: [leg_r, platform]}

actuators:
  - {name: push, body: platform, point: [0.0, 10.5e-3], direction: [1, 0],
     force_limits: [-0.2, 0.2]}

outputs:
  - {name: P, body: platform, point: [0.0, 10.5e-3]}

controlled_output: {name: P, axis: x}
damping: {model: modal, ratios: 0.01}
# the analytic rigid-body case: rigid plates on four hinges
body_model: rigid
