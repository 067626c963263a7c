# The paper's micro-gripper driven by the piezo stack itself (flexgripper.piezo): the stack,
# 4000 times stiffer than the shuttle, is part of the assembly and pins the shuttle's foot,
# so the modes are this mechanism's own; the device takes voltage_command [V], and the
# stack's hysteresis (a 12 % major loop) and creep (1 % a decade) are between the voltage
# and its stroke. Everything else is config/gripper.yaml.
#
# The paper's micro-gripper (Hricko et al., section 3): one piece of aluminium, 0.5 mm plate,
# outline 9.71 mm (height, y) x 5 mm (width, x), right-circular hinges r 0.5 mm t 0.05 mm,
# corner-filleted hinges r 0.1 mm l 0.97 mm t 0.1 mm, two symmetric jaws for objects of
# about 0.2 mm, the actuator at the base, point C at a jaw tip.
#
# The paper's Fig. 4 and 6 are not in its text, so the topology is ours (README, "The
# gripper"): a piezo stack in the base pushes a shuttle up; each side the shuttle lifts a
# lever through a corner-filleted link 0.9 mm inside the lever's right-circular pivot, so
# the lever turns about the pivot and its jaw, 7.5 mm above, swings outwards: a lever
# amplifier of about 8. The jaws are normally closed (0.15 mm apart at rest): the actuator
# opens them, an object of about 0.2 mm fits once each jaw has moved 25 um, and releasing
# the force grips it. Coordinates in m; the gripper is symmetric about x = 0.
name: paper_gripper_piezo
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
  - {name: pivot_r, type: right_circular, radius: 0.5e-3, thickness: 0.05e-3,
     position: [1.9e-3, 1.7e-3], direction: [0, 1], bodies: [base, lever_r]}
  - {name: pivot_l, type: right_circular, radius: 0.5e-3, thickness: 0.05e-3,
     position: [-1.9e-3, 1.7e-3], direction: [0, 1], bodies: [base, lever_l]}
  # links: corner-filleted, shuttle -> lever, vertical, 0.9 mm inside the pivots
  - {name: link_r, type: corner_filleted, length: 0.97e-3, radius: 0.1e-3, thickness: 0.1e-3,
     position: [1.0e-3, 1.715e-3], direction: [0, 1], bodies: [shuttle, lever_r]}
  - {name: link_l, type: corner_filleted, length: 0.97e-3, radius: 0.1e-3, thickness: 0.1e-3,
     position: [-1.0e-3, 1.715e-3], direction: [0, 1], bodies: [shuttle, lever_l]}

actuators:
  # a piezo stack in the base, in series with the shuttle's foot, driven in volts
  # (flexgripper.piezo.stack: a 5 x 5 x 9 mm multilayer stack, 6.5 um at 100 V, 50 N/um)
  - {name: piezo, body: shuttle, point: [0.0, 0.3e-3], direction: [0, 1], reaction_body: base,
     stack: {stiffness: 50.0e6, stroke_per_volt: 65.0e-9, voltage_limits: [0.0, 100.0],
             hysteresis: 0.12, creep: 0.01}}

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
