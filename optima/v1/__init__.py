"""Protobuf messages generated from proto/optima/v1/ by grpc_tools.protoc (--python_out, --pyi_out), committed;
tests/test_wire.py checks they match what the .proto files generate."""
