# compose/flat.yaml spread over two hosts: the plant and the recorder on one, the control
# services on the other. `holostep up FILE` runs it all on one host (the reference);
# `holostep up FILE --host plant` and `--host control` run one half each.
name: twohosts
mode: lockstep
seed: 7
rates: {control_hz: 200, physics_hz: 1000}
router:
  hosts:                          # each host's router listens here for the other hosts
    plant: tcp/10.77.0.1:7447
    control: tcp/10.77.0.2:7447
vehicle: ../../compose/vehicles/default.yaml
scene:
  kind: flat
services:
  recorder: {module: services.recorder.service, host: plant}
  sim: {module: services.sim.service, host: plant}
  drive: {module: services.drive.service, replicas: 7, host: control}
  estimator: {module: services.estimator.service, settings: {method: proposed}, host: control}
  supervisor: {module: services.supervisor.service, settings: {twist: [0.2, 0.0, 0.0], duration_s: 0.5}, host: control}
