from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class SceneFrame(_message.Message):
    __slots__ = ("episode", "step", "x", "y", "heading", "speed", "present", "halted", "crashed", "steering", "throttle", "reward_terms", "lidar", "lidar_beams", "box_half", "road_half_width", "arm_length", "corner_radius", "lane_width", "vehicle_length", "vehicle_width", "lidar_range", "arrived", "driver", "class_label", "class_names")
    class RewardTermsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: FloatList
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[FloatList, _Mapping]] = ...) -> None: ...
    EPISODE_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    HEADING_FIELD_NUMBER: _ClassVar[int]
    SPEED_FIELD_NUMBER: _ClassVar[int]
    PRESENT_FIELD_NUMBER: _ClassVar[int]
    HALTED_FIELD_NUMBER: _ClassVar[int]
    CRASHED_FIELD_NUMBER: _ClassVar[int]
    STEERING_FIELD_NUMBER: _ClassVar[int]
    THROTTLE_FIELD_NUMBER: _ClassVar[int]
    REWARD_TERMS_FIELD_NUMBER: _ClassVar[int]
    LIDAR_FIELD_NUMBER: _ClassVar[int]
    LIDAR_BEAMS_FIELD_NUMBER: _ClassVar[int]
    BOX_HALF_FIELD_NUMBER: _ClassVar[int]
    ROAD_HALF_WIDTH_FIELD_NUMBER: _ClassVar[int]
    ARM_LENGTH_FIELD_NUMBER: _ClassVar[int]
    CORNER_RADIUS_FIELD_NUMBER: _ClassVar[int]
    LANE_WIDTH_FIELD_NUMBER: _ClassVar[int]
    VEHICLE_LENGTH_FIELD_NUMBER: _ClassVar[int]
    VEHICLE_WIDTH_FIELD_NUMBER: _ClassVar[int]
    LIDAR_RANGE_FIELD_NUMBER: _ClassVar[int]
    ARRIVED_FIELD_NUMBER: _ClassVar[int]
    DRIVER_FIELD_NUMBER: _ClassVar[int]
    CLASS_LABEL_FIELD_NUMBER: _ClassVar[int]
    CLASS_NAMES_FIELD_NUMBER: _ClassVar[int]
    episode: int
    step: int
    x: _containers.RepeatedScalarFieldContainer[float]
    y: _containers.RepeatedScalarFieldContainer[float]
    heading: _containers.RepeatedScalarFieldContainer[float]
    speed: _containers.RepeatedScalarFieldContainer[float]
    present: _containers.RepeatedScalarFieldContainer[bool]
    halted: _containers.RepeatedScalarFieldContainer[bool]
    crashed: _containers.RepeatedScalarFieldContainer[bool]
    steering: _containers.RepeatedScalarFieldContainer[float]
    throttle: _containers.RepeatedScalarFieldContainer[float]
    reward_terms: _containers.MessageMap[str, FloatList]
    lidar: _containers.RepeatedScalarFieldContainer[float]
    lidar_beams: int
    box_half: float
    road_half_width: float
    arm_length: float
    corner_radius: float
    lane_width: float
    vehicle_length: float
    vehicle_width: float
    lidar_range: float
    arrived: _containers.RepeatedScalarFieldContainer[bool]
    driver: _containers.RepeatedScalarFieldContainer[int]
    class_label: _containers.RepeatedScalarFieldContainer[int]
    class_names: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, episode: _Optional[int] = ..., step: _Optional[int] = ..., x: _Optional[_Iterable[float]] = ..., y: _Optional[_Iterable[float]] = ..., heading: _Optional[_Iterable[float]] = ..., speed: _Optional[_Iterable[float]] = ..., present: _Optional[_Iterable[bool]] = ..., halted: _Optional[_Iterable[bool]] = ..., crashed: _Optional[_Iterable[bool]] = ..., steering: _Optional[_Iterable[float]] = ..., throttle: _Optional[_Iterable[float]] = ..., reward_terms: _Optional[_Mapping[str, FloatList]] = ..., lidar: _Optional[_Iterable[float]] = ..., lidar_beams: _Optional[int] = ..., box_half: _Optional[float] = ..., road_half_width: _Optional[float] = ..., arm_length: _Optional[float] = ..., corner_radius: _Optional[float] = ..., lane_width: _Optional[float] = ..., vehicle_length: _Optional[float] = ..., vehicle_width: _Optional[float] = ..., lidar_range: _Optional[float] = ..., arrived: _Optional[_Iterable[bool]] = ..., driver: _Optional[_Iterable[int]] = ..., class_label: _Optional[_Iterable[int]] = ..., class_names: _Optional[_Iterable[str]] = ...) -> None: ...

class FloatList(_message.Message):
    __slots__ = ("values",)
    VALUES_FIELD_NUMBER: _ClassVar[int]
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, values: _Optional[_Iterable[float]] = ...) -> None: ...
