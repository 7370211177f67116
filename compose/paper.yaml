# The paper's experiment: the default set over a 125 mm step on the friction-limited vehicle calibrated to the paper's prototype.
name: paper
mode: lockstep
seed: 7
rates: {control_hz: 200, physics_hz: 1000}
vehicle: vehicles/paper-friction-limited.yaml
scene:
  kind: step
  step_height: 0.125
  step_distance: 0.6
  direction: forward
dataflow: services.dataflow  # every key declared once (docs/runtime.md, The dataflow)
services:
  recorder:   # listed first: started first, stopped last, so it sees everything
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
    settings: {speed: 0.25, time_limit_s: 40.0}
