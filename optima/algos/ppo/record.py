"""PPO's record: the behaviour policy's log-probability travels with every step (the importance ratio needs
it), and what the critic reads once more after the segment's last step (the bootstrap: observation,
neighbours, global state, who is active). The values are not recorded: the buffer's critic computes them when
a segment's first unit is served (critic.py), off the acting path. The safety cost travels the same way, for
the cost advantage a constrained update (ppo.constraint) weighs against the reward's, and the travel time for
the lateness constraint (ppo.travel_limit; zeros while it is off); the arrivals, for the training success that
can start it."""

from dataclasses import replace

from optima.algos.schema import (ARRIVED, COST, GLOBAL_STATE, NEIGHBOURS, OBSERVATION, REWARD, TRAVEL, Field,
                                  RecordSchema)

RECORD = RecordSchema((
    replace(OBSERVATION, tail=True),
    replace(NEIGHBOURS, tail=True),
    Field("action", "float32", ("A",)),
    Field("log_prob", "float32"),
    REWARD,
    COST,
    TRAVEL,
    ARRIVED,
    Field("done", "bool"),
    Field("mask", "bool", tail=True),
    replace(GLOBAL_STATE, tail=True),
    Field("policy_version", "int64", per="env"),
))

# consumed by the buffer (GAE, selection of active steps), not sent to the learner
CONSUMED = ("reward", "cost", "travel", "arrived", "done", "mask")
# derived by the buffer: the critic's values (the clipped value losses' anchors) and GAE's advantages and returns
VALUES = ("value", "cost_value", "travel_value")
DERIVED = tuple(Field(name, "float32") for name in (*VALUES, "advantage", "returns", "cost_advantage",
                                                     "cost_returns", "travel_advantage", "travel_returns"))
# the policy's outputs the actor records besides the action
POLICY_OUTPUTS = ("log_prob",)
