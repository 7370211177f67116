# The sim alone, driven by constant-torque stand-ins for the 7 drive agents.
name: simonly
mode: lockstep
rates: {control_hz: 200, physics_hz: 1000}
vehicle: ../../compose/vehicles/default.yaml
scene: {kind: flat}
services:
  sim:
    module: services.sim.service
  drive:
    module: tests.standin_drives
    replicas: 7
    settings: {torque: 0.3, seconds: 1.5}
