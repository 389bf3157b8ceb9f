"""The generated gRPC stubs of proto/dem/v1/dem.proto (never checked in).

The build generates them into ``<build>/client/python/dem/v1/`` (client/python/CMakeLists.txt). They
are found on ``sys.path`` (``PYTHONPATH=build/client/python:client/python``) or in the folder named by
``$DEMSERVICE_STUBS``.
"""
import os
import sys

_folder = os.environ.get("DEMSERVICE_STUBS")
if _folder and _folder not in sys.path:
    sys.path.insert(0, _folder)

try:
    from dem.v1 import dem_pb2 as pb  # noqa: E402
    from dem.v1 import dem_pb2_grpc as pb_grpc  # noqa: E402
except ImportError as e:  # pragma: no cover - a set-up error, said plainly
    raise ImportError(
        "demservice: the generated stubs dem/v1/dem_pb2.py are not on sys.path ("
        + str(e)
        + "). Build the project (cmake --build BUILD generates them into BUILD/client/python), then "
        "PYTHONPATH=BUILD/client/python:client/python or DEMSERVICE_STUBS=BUILD/client/python."
    ) from e

__all__ = ["pb", "pb_grpc"]
