from optima.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ObservationBatch(_message.Message):
    __slots__ = ("header", "observation", "neighbours", "global_state", "active", "policy")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    NEIGHBOURS_FIELD_NUMBER: _ClassVar[int]
    GLOBAL_STATE_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_FIELD_NUMBER: _ClassVar[int]
    POLICY_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    observation: _common_pb2.Tensor
    neighbours: _common_pb2.Tensor
    global_state: _common_pb2.Tensor
    active: _common_pb2.Tensor
    policy: _common_pb2.Tensor
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., observation: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., neighbours: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., global_state: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., active: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., policy: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...

class ActionReply(_message.Message):
    __slots__ = ("header", "policy_version", "outputs")
    class OutputsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: _common_pb2.Tensor
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    OUTPUTS_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    policy_version: int
    outputs: _containers.MessageMap[str, _common_pb2.Tensor]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., policy_version: _Optional[int] = ..., outputs: _Optional[_Mapping[str, _common_pb2.Tensor]] = ...) -> None: ...

class TrajectorySegment(_message.Message):
    __slots__ = ("header", "env_index", "algo", "agent", "env", "tail", "carried")
    class AgentEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: _common_pb2.Tensor
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...
    class EnvEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: _common_pb2.Tensor
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...
    class TailEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: _common_pb2.Tensor
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ENV_INDEX_FIELD_NUMBER: _ClassVar[int]
    ALGO_FIELD_NUMBER: _ClassVar[int]
    AGENT_FIELD_NUMBER: _ClassVar[int]
    ENV_FIELD_NUMBER: _ClassVar[int]
    TAIL_FIELD_NUMBER: _ClassVar[int]
    CARRIED_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    env_index: int
    algo: str
    agent: _containers.MessageMap[str, _common_pb2.Tensor]
    env: _containers.MessageMap[str, _common_pb2.Tensor]
    tail: _containers.MessageMap[str, _common_pb2.Tensor]
    carried: _common_pb2.Tensor
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., env_index: _Optional[int] = ..., algo: _Optional[str] = ..., agent: _Optional[_Mapping[str, _common_pb2.Tensor]] = ..., env: _Optional[_Mapping[str, _common_pb2.Tensor]] = ..., tail: _Optional[_Mapping[str, _common_pb2.Tensor]] = ..., carried: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...

class TrainingBatch(_message.Message):
    __slots__ = ("header", "algo", "agent", "env", "learner_version", "mean_version_gap", "episode_cost", "episode_success", "episode_travel")
    class AgentEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: _common_pb2.Tensor
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...
    class EnvEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: _common_pb2.Tensor
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ALGO_FIELD_NUMBER: _ClassVar[int]
    AGENT_FIELD_NUMBER: _ClassVar[int]
    ENV_FIELD_NUMBER: _ClassVar[int]
    LEARNER_VERSION_FIELD_NUMBER: _ClassVar[int]
    MEAN_VERSION_GAP_FIELD_NUMBER: _ClassVar[int]
    EPISODE_COST_FIELD_NUMBER: _ClassVar[int]
    EPISODE_SUCCESS_FIELD_NUMBER: _ClassVar[int]
    EPISODE_TRAVEL_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    algo: str
    agent: _containers.MessageMap[str, _common_pb2.Tensor]
    env: _containers.MessageMap[str, _common_pb2.Tensor]
    learner_version: int
    mean_version_gap: float
    episode_cost: float
    episode_success: float
    episode_travel: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., algo: _Optional[str] = ..., agent: _Optional[_Mapping[str, _common_pb2.Tensor]] = ..., env: _Optional[_Mapping[str, _common_pb2.Tensor]] = ..., learner_version: _Optional[int] = ..., mean_version_gap: _Optional[float] = ..., episode_cost: _Optional[float] = ..., episode_success: _Optional[float] = ..., episode_travel: _Optional[float] = ...) -> None: ...

class WeightsAnnouncement(_message.Message):
    __slots__ = ("header", "version")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    version: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., version: _Optional[int] = ...) -> None: ...

class WeightsBlob(_message.Message):
    __slots__ = ("header", "version", "safetensors", "sha256", "algo")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    SAFETENSORS_FIELD_NUMBER: _ClassVar[int]
    SHA256_FIELD_NUMBER: _ClassVar[int]
    ALGO_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    version: int
    safetensors: bytes
    sha256: str
    algo: str
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., version: _Optional[int] = ..., safetensors: _Optional[bytes] = ..., sha256: _Optional[str] = ..., algo: _Optional[str] = ...) -> None: ...

class BufferFlow(_message.Message):
    __slots__ = ("header", "accepting", "taken")
    class TakenEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ACCEPTING_FIELD_NUMBER: _ClassVar[int]
    TAKEN_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    accepting: bool
    taken: _containers.ScalarMap[str, int]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., accepting: _Optional[bool] = ..., taken: _Optional[_Mapping[str, int]] = ...) -> None: ...

class EpisodeMetrics(_message.Message):
    __slots__ = ("header", "policy_version", "metrics", "episode_return")
    class MetricsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    METRICS_FIELD_NUMBER: _ClassVar[int]
    EPISODE_RETURN_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    policy_version: int
    metrics: _containers.ScalarMap[str, float]
    episode_return: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., policy_version: _Optional[int] = ..., metrics: _Optional[_Mapping[str, float]] = ..., episode_return: _Optional[float] = ...) -> None: ...

class ServiceStatus(_message.Message):
    __slots__ = ("header", "state", "counters", "policy_version")
    class CountersEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    state: str
    counters: _containers.ScalarMap[str, float]
    policy_version: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., state: _Optional[str] = ..., counters: _Optional[_Mapping[str, float]] = ..., policy_version: _Optional[int] = ...) -> None: ...
