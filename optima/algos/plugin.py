"""What an algorithm declares about itself. Each algorithm is a folder `optima/algos/<name>/` whose `__init__`
holds one `ALGORITHM`; `optima/algos/__init__.py` lists the folders (the registry). Everything that names
algorithms (the config's sections and choices, the CLI, the services' wiring, the launcher's curves) reads
them from there. This module imports nothing heavy: the config layer reads it."""

from __future__ import annotations

from dataclasses import dataclass, field

# the launcher's algorithm-neutral learner curves (curves.csv, the plots); an algorithm maps the ones it has.
# The constraint's: the episode cost and training success the buffer measured, the limit, the multiplier and
# the schedule's fraction the constraint started at; the lateness constraint's travel time, limit and multiplier.
# The last seven are what a collapse or a stall is diagnosed by: how far each update moves the policy
# (approximate KL, clipped fraction), its exploration (log-std), how well the critic predicts the reward's, the
# cost's and the travel time's returns (explained variance of each head), its step.
CURVES = ("policy_loss", "critic_loss", "entropy", "episode_cost", "episode_success", "cost_limit",
          "cost_multiplier", "constraint_start", "episode_travel", "travel_limit", "travel_multiplier", "approx_kl",
          "clip_fraction", "log_std", "explained_variance", "cost_explained_variance",
          "travel_explained_variance", "lr")


@dataclass(frozen=True)
class Algorithm:
    name: str
    """its config section and `algo.name` value (the folder's name)"""
    config: type
    """its section's dataclass (every field with a docstring and bounds)"""
    summary: str
    """one line for `--help` and the docs"""
    record: str
    """module with RECORD, CONSUMED, DERIVED, POLICY_OUTPUTS: what the actor records, what a batch carries"""
    store: str
    """module with make_store(config): the buffer's strategy"""
    policy: str
    """module with make_policy(config, spec): the inference-side policy (what weights messages carry)"""
    learner: str
    """module with Learner(config, spec, device, seed)"""
    on_policy: bool
    """a batch is buffer.batch_sequences agent-sequences (the on-policy queue); else the section's batch_size x
    updates_per_batch agent-steps per learner (replay)"""
    squashed_actions: bool
    """the recorded action lies in [-1, 1] (a tanh policy); PPO records its raw Gaussian sample instead"""
    critic: str = ""
    """module with SegmentCritic(policy, refresh): values the buffer computes for its store, with the weights it
    keeps current (PPO's GAE); empty: the store needs none and the buffer no weights"""
    bf16: bool = False
    """learner.precision bf16 (and its choice under auto) is implemented"""
    compiled: bool = False
    """learner.compile is implemented: the Learner has compile(batch), which compiles its minibatch's forward
    pass and loss with torch.compile and warms it up on `batch`"""
    curves: dict[str, str] = field(default_factory=lambda: {"policy_loss": "policy_loss",
                                                            "critic_loss": "critic_loss"})
    """launcher curve (CURVES) -> the learner's loss part it shows"""

    def __post_init__(self) -> None:
        unknown = sorted(set(self.curves) - set(CURVES))
        if unknown:
            raise ValueError(f"algorithm {self.name}: curves {unknown} are not launcher curves {CURVES}")
