"""Every key of the vehicle's process set, who puts it, who reads it and how late (stack.dataflow).

Roles: the plant (the sim, or the hardware bridge in its place) closes the loop every tick; the
drives, one per wheel, answer its state; the estimator reads all drives' reports; the supervisor
turns the body state into wheel references. Every input but the plant's own state reaches its
consumer one tick late, which is what lets lockstep run all nodes of a tick at once; the plant
applies commands one tick late for the same reason. The recorder is not an edge: it watches
every node's outputs as telemetry. Periods are one tick unless a compose file slows the estimator
or the supervisor (docs/runtime.md, Multi-rate); the plant and the drives step every tick.
"""

from __future__ import annotations

from schemas.messages import (
    BodyCommand,
    BodyState,
    EStop,
    Resume,
    SlipEstimate,
    SupervisorStatus,
    WheelCommand,
    WheelReferences,
    WheelStates,
)
from stack.dataflow import OPERATOR, Dataflow, Topic, Use

PLANT, DRIVE, ESTIMATOR, SUPERVISOR, RECORDER = "plant", "drive", "estimator", "supervisor", "recorder"

WHEEL_STATES = Topic("wheels/state", WheelStates, PLANT, about="every wheel's angle, speed and load")
BODY_STATE = Topic("body/state", BodyState, PLANT, about="link angles, pitch, roll; pose and contacts in a sim")
WHEEL_COMMAND = Topic(
    "wheel/{i}/command",
    WheelCommand,
    DRIVE,
    origin="wheel",  # drive i puts only wheel i's command: one claiming another wheel is refused
    about="a wheel's torque, and its v_ref, v and load for the estimator",
)
SLIP_ESTIMATE = Topic("slip/estimate", SlipEstimate, ESTIMATOR, about="the factor c (or one per wheel)")
WHEEL_REFERENCES = Topic("wheels/ref", WheelReferences, SUPERVISOR, about="rim speed references, torque off")
SUPERVISOR_STATUS = Topic("supervisor/status", SupervisorStatus, SUPERVISOR, about="mission phase, fault")
ESTOP = Topic("estop", EStop, OPERATOR, period=None, about="holostep estop")
BODY_COMMAND = Topic("body/command", BodyCommand, OPERATOR, period=None, about="an operator's body twist")
RESUME = Topic("resume", Resume, OPERATOR, period=None, about="holostep resume, after a recoverable safe stop")

FLOW = Dataflow(
    topics=(
        WHEEL_STATES,
        BODY_STATE,
        WHEEL_COMMAND,
        SLIP_ESTIMATE,
        WHEEL_REFERENCES,
        SUPERVISOR_STATUS,
        ESTOP,
        BODY_COMMAND,
        RESUME,
    ),
    uses=(
        Use(WHEEL_COMMAND, PLANT, delay=1),
        Use(ESTOP, PLANT, latest=True),
        Use(SUPERVISOR_STATUS, PLANT, latest=True),
        Use(WHEEL_STATES, DRIVE),
        Use(WHEEL_REFERENCES, DRIVE, delay=1),
        Use(SLIP_ESTIMATE, DRIVE, delay=1),
        Use(WHEEL_COMMAND, ESTIMATOR),
        Use(BODY_STATE, SUPERVISOR),
        Use(ESTOP, SUPERVISOR, latest=True),
        Use(BODY_COMMAND, SUPERVISOR, latest=True),
        Use(RESUME, SUPERVISOR, latest=True),
    ),
    watchers=(RECORDER,),
    finisher=SUPERVISOR,  # the mission ends a run; a run.finished from anyone else is refused
    # the plant advances the physics one control period a step, and the drives close the torque loop on it
    every_tick=(PLANT, DRIVE),
)
