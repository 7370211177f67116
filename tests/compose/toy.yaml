# Runtime test set: toy plant, 7 answering agents, a mixer whose output the agents use one tick late.
name: toy
mode: lockstep
rates: {control_hz: 100}
timeouts: {lockstep_s: 5.0}
services:
  plant:
    module: tests.toy_nodes
    settings: {ticks: 2000, n: 7}
  agent:
    module: tests.toy_nodes
    replicas: 7
  mixer:
    module: tests.toy_nodes
