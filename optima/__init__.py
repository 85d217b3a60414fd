"""OPTIMA: distributed multi-agent reinforcement learning for connected vehicles at an intersection."""

__version__ = "0.1.0"
