# The robot's process set against 7 emulated CiA 402 drives on a loopback software CAN bus:
# compose/hardware.yaml with the drives emulated (services/hwbridge/emulator.py), for demos and
# tests without hardware. Differs from step125.yaml only in the plant (hardware bridge + drive
# emulator instead of the sim), mode realtime, and a flat scene with flat kinematics: the emulated
# wheels turn freely under a modelled load, there is no ground, body pose or link angle to know.
name: hardware-emulated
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
  drives:     # the emulated drives: one process hosting node IDs 1..7 (the bridge's node_ids)
    module: services.hwbridge.emulator
    settings:
      <<: &bus
        interface: udp_multicast   # python-can's, kept on loopback by services/hwbridge/bus.py
        channel: 239.74.163.2      # a --set of the channel names both: drives.channel and hwbridge.channel
      inertia: 0.017               # loaded: each wheel carries a seventh of the body
    priority: 20                   # SCHED_FIFO, as a drive's own CPU would answer: stack/realtime.py
  hwbridge:
    module: services.hwbridge.service
    settings:
      <<: *bus
    priority: 20               # SCHED_FIFO: stack/realtime.py says why
  drive:
    module: services.drive.service
    replicas: 7
  estimator:
    module: services.estimator.service
    settings: {method: proposed}
  supervisor:
    module: services.supervisor.service
    settings: {speed: 0.25, kinematics: flat, duration_s: 10.0, time_limit_s: 40.0}
