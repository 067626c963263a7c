# A variant of config/gripper.yaml for the robustness checks of the controller (the same
# controller, unchanged, must stay stable on it): every hinge 10 % thinner (stiffness
# about -25 %, first mode 780 Hz, static gain +34 %).
# Everything else is gripper.yaml's (test/test_control.py checks that they do not drift).
name: paper_gripper_thin
description: >-
  Lever-amplified, normally-closed micro-gripper of the paper's dimensions (aluminium,
  9.71 mm x 5 mm x 0.5 mm, 2 right-circular pivots, 2 corner-filleted links).
material: aluminium          # E 70 GPa, rho 2700 kg/m^3, nu 0.35, yield 276 MPa
plate_thickness: 0.5e-3      # [m], the out-of-plane width of every hinge and body
plane: stress
hinge_method: default        # 2-D FEM of each hinge profile (fast mesh), cached
segments: 4                  # per hinge (paper eq. 3)
mass_model: consistent

bodies:
  - name: base
    grounded: true
    # bottom bar with a pocket for the shuttle's stem, and the two posts the pivots stand on
    outline: [[-2.5e-3, 0.0], [2.5e-3, 0.0], [2.5e-3, 1.2e-3], [1.35e-3, 1.2e-3],
              [1.35e-3, 0.75e-3], [0.5e-3, 0.75e-3], [0.5e-3, 0.2e-3], [-0.5e-3, 0.2e-3],
              [-0.5e-3, 0.75e-3], [-1.35e-3, 0.75e-3], [-1.35e-3, 1.2e-3], [-2.5e-3, 1.2e-3]]
  - name: shuttle
    # a stem in the base's pocket (the piezo pushes its foot) and two wings under the links
    outline: [[-0.4e-3, 0.3e-3], [0.4e-3, 0.3e-3], [0.4e-3, 0.85e-3], [1.25e-3, 0.85e-3],
              [1.25e-3, 1.23e-3], [-1.25e-3, 1.23e-3], [-1.25e-3, 0.85e-3], [-0.4e-3, 0.85e-3]]
  - name: lever_r
    # block on the two hinges, arm, and the jaw; the jaw's inner face is at x = 75 um
    outline: [[0.8e-3, 2.2e-3], [2.5e-3, 2.2e-3], [2.5e-3, 3.0e-3], [1.5e-3, 3.6e-3],
              [0.9e-3, 8.3e-3], [0.6e-3, 8.6e-3], [0.6e-3, 9.71e-3], [0.075e-3, 9.71e-3],
              [0.075e-3, 8.9e-3], [0.3e-3, 8.6e-3], [0.4e-3, 3.6e-3], [0.8e-3, 3.0e-3]]
  - name: lever_l
    outline: [[-0.8e-3, 2.2e-3], [-0.8e-3, 3.0e-3], [-0.4e-3, 3.6e-3], [-0.3e-3, 8.6e-3],
              [-0.075e-3, 8.9e-3], [-0.075e-3, 9.71e-3], [-0.6e-3, 9.71e-3], [-0.6e-3, 8.6e-3],
              [-0.9e-3, 8.3e-3], [-1.5e-3, 3.6e-3], [-2.5e-3, 3.0e-3], [-2.5e-3, 2.2e-3]]

hinges:
  # pivots: right-circular, base -> lever, vertical, centred 1.9 mm off the axis
  - {name: pivot_r, type: right_circular, radius: 0.5e-3, thickness: 0.045e-3,
     position: [1.9e-3, 1.7e-3], direction: [0, 1], bodies: [base, lever_r]}
  - {name: pivot_l, type: right_circular, radius: 0.5e-3, thickness: 0.045e-3,
     position: [-1.9e-3, 1.7e-3], direction: [0, 1], bodies: [base, lever_l]}
  # links: corner-filleted, shuttle -> lever, vertical, 0.9 mm inside the pivots
  - {name: link_r, type: corner_filleted, length: 0.97e-3, radius: 0.1e-3, thickness: 0.09e-3,
     position: [1.0e-3, 1.715e-3], direction: [0, 1], bodies: [shuttle, lever_r]}
  - {name: link_l, type: corner_filleted, length: 0.97e-3, radius: 0.1e-3, thickness: 0.09e-3,
     position: [-1.0e-3, 1.715e-3], direction: [0, 1], bodies: [shuttle, lever_l]}

actuators:
  # piezo stack in the base, pushing the shuttle's foot up (a stack pushes only)
  - {name: piezo, body: shuttle, point: [0.0, 0.3e-3], direction: [0, 1], reaction_body: base,
     force_limits: [0.0, 0.5]}

outputs:
  - {name: C, body: lever_r, point: [0.075e-3, 9.71e-3]}       # right jaw tip
  - {name: jaw_l, body: lever_l, point: [-0.075e-3, 9.71e-3]}  # left jaw tip
  - {name: input, body: shuttle, point: [0.0, 0.3e-3]}         # where the piezo pushes

controlled_output: {name: C, axis: x}    # the jaw opens along +x

# the jaws' inner faces, where an object is gripped; each moves with its tip
jaws:
  - {name: jaw_r, output: C, face: [[0.075e-3, 8.9e-3], [0.075e-3, 9.71e-3]]}
  - {name: jaw_l, output: jaw_l, face: [[-0.075e-3, 8.9e-3], [-0.075e-3, 9.71e-3]]}

damping: {model: rayleigh, ratios: [0.01, 0.01], modes: [1, 2]}

# what the device's sensors read (flexgripper/sensing/spec.py gives each default and its
# source; sim parameter sensors: ideal reads the truth): a capacitive sensor at C along x,
# and half-bridge strain gauges at the necks of the right pivot and link
sensors:
  displacement: {range: 500e-6, noise_density: 0.16e-9, bandwidth: 5000.0, adc_bits: 16}
  strain_gauges:
    - {hinge: pivot_r, bridge: half}
    - {hinge: link_r, bridge: half}
