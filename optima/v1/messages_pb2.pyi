from optima.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ObservationBatch(_message.Message):
    __slots__ = ("header", "observation", "neighbours", "global_state", "active")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    NEIGHBOURS_FIELD_NUMBER: _ClassVar[int]
    GLOBAL_STATE_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    observation: _common_pb2.Tensor
    neighbours: _common_pb2.Tensor
    global_state: _common_pb2.Tensor
    active: _common_pb2.Tensor
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., observation: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., neighbours: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., global_state: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., active: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...

class ActionReply(_message.Message):
    __slots__ = ("header", "request_sequence", "policy_version", "action", "log_prob", "value")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    REQUEST_SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    LOG_PROB_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    request_sequence: int
    policy_version: int
    action: _common_pb2.Tensor
    log_prob: _common_pb2.Tensor
    value: _common_pb2.Tensor
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., request_sequence: _Optional[int] = ..., policy_version: _Optional[int] = ..., action: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., log_prob: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...

class TrajectorySegment(_message.Message):
    __slots__ = ("header", "env_index", "observation", "neighbours", "global_state", "neighbour_index", "action", "log_prob", "value", "reward", "reward_terms", "done", "mask", "policy_version", "bootstrap_value")
    class RewardTermsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: _common_pb2.Tensor
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ENV_INDEX_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    NEIGHBOURS_FIELD_NUMBER: _ClassVar[int]
    GLOBAL_STATE_FIELD_NUMBER: _ClassVar[int]
    NEIGHBOUR_INDEX_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    LOG_PROB_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    REWARD_TERMS_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    MASK_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    BOOTSTRAP_VALUE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    env_index: int
    observation: _common_pb2.Tensor
    neighbours: _common_pb2.Tensor
    global_state: _common_pb2.Tensor
    neighbour_index: _common_pb2.Tensor
    action: _common_pb2.Tensor
    log_prob: _common_pb2.Tensor
    value: _common_pb2.Tensor
    reward: _common_pb2.Tensor
    reward_terms: _containers.MessageMap[str, _common_pb2.Tensor]
    done: _common_pb2.Tensor
    mask: _common_pb2.Tensor
    policy_version: _common_pb2.Tensor
    bootstrap_value: _common_pb2.Tensor
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., env_index: _Optional[int] = ..., observation: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., neighbours: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., global_state: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., neighbour_index: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., action: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., log_prob: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., reward: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., reward_terms: _Optional[_Mapping[str, _common_pb2.Tensor]] = ..., done: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., mask: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., policy_version: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., bootstrap_value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ...) -> None: ...

class TrainingBatch(_message.Message):
    __slots__ = ("header", "observation", "neighbours", "global_state", "action", "log_prob", "value", "advantage", "return_", "policy_version", "learner_version", "mean_version_gap")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    NEIGHBOURS_FIELD_NUMBER: _ClassVar[int]
    GLOBAL_STATE_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    LOG_PROB_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    ADVANTAGE_FIELD_NUMBER: _ClassVar[int]
    RETURN__FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    LEARNER_VERSION_FIELD_NUMBER: _ClassVar[int]
    MEAN_VERSION_GAP_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    observation: _common_pb2.Tensor
    neighbours: _common_pb2.Tensor
    global_state: _common_pb2.Tensor
    action: _common_pb2.Tensor
    log_prob: _common_pb2.Tensor
    value: _common_pb2.Tensor
    advantage: _common_pb2.Tensor
    return_: _common_pb2.Tensor
    policy_version: _common_pb2.Tensor
    learner_version: int
    mean_version_gap: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., observation: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., neighbours: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., global_state: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., action: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., log_prob: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., value: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., advantage: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., return_: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., policy_version: _Optional[_Union[_common_pb2.Tensor, _Mapping]] = ..., learner_version: _Optional[int] = ..., mean_version_gap: _Optional[float] = ...) -> None: ...

class WeightsAnnouncement(_message.Message):
    __slots__ = ("header", "version", "size_bytes", "sha256")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    SIZE_BYTES_FIELD_NUMBER: _ClassVar[int]
    SHA256_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    version: int
    size_bytes: int
    sha256: str
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., version: _Optional[int] = ..., size_bytes: _Optional[int] = ..., sha256: _Optional[str] = ...) -> None: ...

class WeightsBlob(_message.Message):
    __slots__ = ("header", "version", "safetensors", "sha256")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    SAFETENSORS_FIELD_NUMBER: _ClassVar[int]
    SHA256_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    version: int
    safetensors: bytes
    sha256: str
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., version: _Optional[int] = ..., safetensors: _Optional[bytes] = ..., sha256: _Optional[str] = ...) -> None: ...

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
    __slots__ = ("header", "state", "counters", "accepting", "policy_version")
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
    ACCEPTING_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    state: str
    counters: _containers.ScalarMap[str, float]
    accepting: bool
    policy_version: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., state: _Optional[str] = ..., counters: _Optional[_Mapping[str, float]] = ..., accepting: _Optional[bool] = ..., policy_version: _Optional[int] = ...) -> None: ...
