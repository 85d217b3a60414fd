"""Transport: the protobuf messages (generated into optima/v1/ from proto/), their codec, the Zenoh key
space and session options. Imports zenoh and protobuf, never torch or the simulator."""
