# The robot: the full process set with the hardware bridge as the plant, on socketcan can0.
# Differs from step125.yaml only in the plant (services.hwbridge.service instead of the sim),
# mode realtime, and a flat scene with flat kinematics: on the robot there is no ground truth
# (pose, step position) for a step mission, and without link encoders no link angles.
#
# Wiring assumed (docs/hardware.md, "Bring-up"):
# - one CAN bus, 1 Mbit/s, 120 ohm at both ends, brought up before the run:
#     ip link set can0 up type can bitrate 1000000 restart-ms 100
# - seven CiA 402 drives, node ID = wheel index + 1 in vehicle-file order
#   (1 front_left, 2 front_right, 3 middle_left, 4 middle_centre, 5 middle_right, 6 rear_left, 7 rear_right),
#   each with a motor encoder and a 20:1 gearbox, mounted so positive torque drives the wheel along its
#   drive direction (else set polarity: -1 for that wheel);
# - the drives' hardware enable / STO wired to the e-stop chain, independent of this software.
# Another bus: --set hwbridge.interface=... --set hwbridge.channel=...
name: hardware
mode: realtime
seed: 7
rates: {control_hz: 200, physics_hz: 1000}
vehicle: vehicles/default.yaml
scene:
  kind: flat
dataflow: services.dataflow  # every key declared once (docs/runtime.md, The dataflow)
services:
  recorder:   # listed first: started first, stopped last, so it sees everything
    module: services.recorder.service
  hwbridge:
    module: services.hwbridge.service
    settings:
      interface: socketcan
      channel: can0
      node_ids: [1, 2, 3, 4, 5, 6, 7]
      mode_of_operation: cyclic_synchronous_torque   # or profile_torque
      gear_ratio: 20.0
      heartbeat_ms: 50
    priority: 40              # SCHED_FIFO; needs root, CAP_SYS_NICE or an rtprio limit
  drive:
    module: services.drive.service
    replicas: 7
  estimator:
    module: services.estimator.service
    settings: {method: proposed}
  supervisor:
    module: services.supervisor.service
    settings: {speed: 0.25, kinematics: flat, duration_s: 10.0, time_limit_s: 40.0}
