# Flat floor: holonomic driving at a commanded body twist for a fixed time.
name: flat
mode: lockstep
seed: 7
rates: {control_hz: 200, physics_hz: 1000}
vehicle: vehicles/default.yaml
scene:
  kind: flat
dataflow: services.dataflow  # every key declared once (docs/runtime.md, The dataflow)
services:
  recorder:
    module: services.recorder.service
  sim:
    module: services.sim.service
  drive:
    module: services.drive.service
    replicas: 7
  estimator:
    module: services.estimator.service
    settings: {method: proposed}
  supervisor:
    module: services.supervisor.service
    settings: {twist: [0.2, 0.0, 0.0], duration_s: 6.0}
