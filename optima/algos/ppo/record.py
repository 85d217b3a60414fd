"""PPO's record: the behaviour policy's log-probability and value travel with every step (GAE and the
importance ratio need them), the value once more after the segment's last step (the bootstrap). The safety
cost and the cost critic's value travel the same way, for the cost advantage a constrained update
(ppo.constraint) weighs against the reward's, and the travel time with its value for the lateness constraint
(ppo.travel_limit; zeros while it is off); the arrivals, for the training success that can start it."""

from optima.algos.schema import (ARRIVED, COST, GLOBAL_STATE, NEIGHBOURS, OBSERVATION, REWARD, TRAVEL, Field,
                                  RecordSchema)

RECORD = RecordSchema((
    OBSERVATION,
    NEIGHBOURS,
    Field("action", "float32", ("A",)),
    Field("log_prob", "float32"),
    Field("value", "float32", tail=True),
    Field("cost_value", "float32", tail=True),
    Field("travel_value", "float32", tail=True),
    REWARD,
    COST,
    TRAVEL,
    ARRIVED,
    Field("done", "bool"),
    Field("mask", "bool"),
    GLOBAL_STATE,
    Field("policy_version", "int64", per="env"),
))

# consumed by the buffer (GAE, selection of active steps), not sent to the learner
CONSUMED = ("reward", "cost", "travel", "arrived", "done", "mask")
DERIVED = (Field("advantage", "float32"), Field("returns", "float32"), Field("cost_advantage", "float32"),
           Field("cost_returns", "float32"), Field("travel_advantage", "float32"), Field("travel_returns", "float32"))
# the policy's outputs the actor records besides the action
POLICY_OUTPUTS = ("log_prob", "value", "cost_value", "travel_value")
