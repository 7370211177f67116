# The base of the regime family (docs/vehicle.md, The regime family): the default vehicle with the
# issue-6 calibration (lines marked "calibrated"), made under the contact model before session 5.
# `holostep experiment calibrate --ratio R` scales its grip and torque into a vehicle of regime R;
# compose/paper.yaml uses the friction-limited one, paper-friction-limited.yaml.
# Frames: body x forward, y left, z up, origin at the body's centre of mass.
# Link angles are positive when the link tip rises relative to the body.
name: holostep-paper-calibrated

body:
  mass: 14.0                     # kg: frame, batteries, electronics
  size: [0.56, 0.38, 0.08]       # m: collision box; bottom 186 mm above the floor clears a 125 mm step
  inertia: [0.176, 0.373, 0.534] # kg m^2: solid box of that size and mass
  start_height: 0.226            # m: wheel centres 160 mm below the body origin, radius 66 mm

# Front and rear arms pivot coaxially with the middle wheels (at wheel-centre height, so the step
# face's push has no moment about the pivot and face friction alone lifts the pair) and reach out
# 0.34 m to a roll sub-link carrying a wheel pair. The spring presses the pair onto the floor with
# ~47 N + the arm's own weight; the body floats between the two springs, so each group rises in turn.
links:
  - name: front
    pivot: [0.0, 0.0, -0.16]
    axis: [0.0, -1.0, 0.0]       # positive angle lifts the front pair
    arm: [1.0, 0.0, 0.0]
    length: 0.34
    spring_rate: 65.0            # N m/rad: calibrated (docs/vehicle.md, Calibration); > m g h of the body (22 N m/rad)
    spring_preload: 16.0         # N m at angle 0: 47 N at the 0.34 m tip
    damping: 5.0                 # N m s/rad: a rotary damper, zeta ~0.6 on the arm (docs/vehicle.md, Links)
    friction: 0.15               # N m: plain bronze bushing, mu 0.1 on a 20 mm pin at ~150 N
    limits: [-0.6, 0.6]          # rad: +-34 deg, a 125 mm step needs +-22 deg
    mass: 1.0
    inertia: [0.001, 0.010, 0.010]  # 1 kg over 0.34 m
    roll: {axis: [1.0, 0.0, 0.0], limit: 0.35, damping: 0.2, mass: 0.8, inertia: [0.008, 0.001, 0.008]}
  - name: rear
    pivot: [0.0, 0.0, -0.16]
    axis: [0.0, 1.0, 0.0]        # positive angle lifts the rear pair
    arm: [-1.0, 0.0, 0.0]
    length: 0.34
    spring_rate: 65.0
    spring_preload: 16.0
    damping: 5.0
    friction: 0.15
    limits: [-0.6, 0.6]
    mass: 1.0
    inertia: [0.001, 0.010, 0.010]  # 1 kg over 0.34 m
    roll: {axis: [1.0, 0.0, 0.0], limit: 0.35, damping: 0.2, mass: 0.8, inertia: [0.008, 0.001, 0.008]}

# Drive directions at +-30 deg from x in an X pattern: every wheel pushes mostly forward (climbing),
# and the y components and lever arms make vx, vy and wz all reachable (Jacobian rank 3).
wheels:
  - {name: front_left,  group: front,  carrier: front, position: [0.0, 0.17, 0.0],   drive_direction: [0.8660, -0.5], radius: 0.066, width: 0.035, mass: 0.6}
  - {name: front_right, group: front,  carrier: front, position: [0.0, -0.17, 0.0],  drive_direction: [0.8660, 0.5],  radius: 0.066, width: 0.035, mass: 0.6}
  - {name: middle_left, group: middle, carrier: body,  position: [0.0, 0.17, -0.16], drive_direction: [0.8660, 0.5],  radius: 0.066, width: 0.035, mass: 0.6}
  - name: middle_centre
    group: middle
    carrier: body
    position: [0.0, 0.0, -0.16]
    drive_direction: [1.0, 0.0]
    radius: 0.066
    width: 0.035
    mass: 0.6
    # Spring-loaded drive unit: the middle side wheels already fix the body's height and roll, so a
    # third rigid wheel on the same line would be a redundant contact whose load is indeterminate
    # (in the sim it floated at 0 N). On a slide it carries its spring's force: the preload plus the
    # unit's own weight (~9 N) gives a third of the middle group's share, so the three share equally.
    mount: {spring_rate: 1000.0, preload: 16.0, damping: 30.0, travel: [-0.03, 0.03], mass: 0.3}
  - {name: middle_right, group: middle, carrier: body, position: [0.0, -0.17, -0.16], drive_direction: [0.8660, -0.5], radius: 0.066, width: 0.035, mass: 0.6}
  - {name: rear_left,   group: rear,   carrier: rear,  position: [0.0, 0.17, 0.0],   drive_direction: [0.8660, 0.5],  radius: 0.066, width: 0.035, mass: 0.6}
  - {name: rear_right,  group: rear,   carrier: rear,  position: [0.0, -0.17, 0.0],  drive_direction: [0.8660, -0.5], radius: 0.066, width: 0.035, mass: 0.6}

motor:
  torque_limit: 2.5        # N m at the wheel: calibrated (docs/vehicle.md, Calibration)
  rotor_inertia: 0.002     # kg m^2 reflected through the gearbox
  no_load_speed: 12.0      # rad/s at the wheel (0.79 m/s rim speed)

friction:
  peak_mu: 0.85            # rubber on dusty concrete, at the peak slip: calibrated
  sliding_mu: 0.55         # fully spinning (S = 1): calibrated
  peak_slip: 0.15
  axle_mu: 0.02            # along the axle: the free rollers turn on bearings
