"""Exceptions of the DEM service client.

Every failed call raises a :class:`DemError` (a subclass per gRPC status). A refused input raises
:class:`InvalidArgument`, which carries the field, the value and the allowed range as data: the
server sends them in the status details (``dem.v1.ErrorStatus`` holding a ``dem.v1.FieldViolation``,
laid out like ``google.rpc.Status``), so nothing is parsed out of the message.
"""
import grpc

from ._stubs import pb

_DETAILS_KEY = "grpc-status-details-bin"
_VIOLATION_TYPE = "type.googleapis.com/dem.v1.FieldViolation"


class DemError(Exception):
    """A call the server (or the client) refused. ``code`` is the grpc.StatusCode (None: the client's)."""

    def __init__(self, message, code=None):
        super().__init__(message)
        self.message = message
        self.code = code


class InvalidArgument(DemError, ValueError):
    """An input outside what is allowed.

    field:   the wire's name of the field ("rd", "sigma3_pa", "triaxial.final_strain",
             "material.contact_modulus_pa"), as in proto/dem/v1/dem.proto
    value:   its value as the server shows it, in the wire's units (SI, fractions)
    allowed: what is allowed, in the wire's units
    keyword: the keyword argument of this client that set the field ("rd", "sigma3", "ec"), or None
    field, value and allowed are None when the refusal is not about one field.
    """

    def __init__(self, message, field=None, value=None, allowed=None, keyword=None, code=None):
        super().__init__(message, code or grpc.StatusCode.INVALID_ARGUMENT)
        self.field = field
        self.value = value
        self.allowed = allowed
        self.keyword = keyword


class NotFound(DemError, LookupError):
    """No such job, experiment or campaign."""


class PermissionDenied(DemError):
    """No token, an unknown token, or a token whose roles do not allow the call."""


class Unavailable(DemError, ConnectionError):
    """The server cannot be reached (or did not answer within the deadline)."""


class JobNotSucceeded(DemError):
    """Results were asked of a job that has not succeeded (``job`` is the dem.v1.Job)."""

    def __init__(self, message, job):
        super().__init__(message, grpc.StatusCode.FAILED_PRECONDITION)
        self.job = job


def field_violation(error):
    """The dem.v1.FieldViolation in the status details of a grpc.RpcError, or None."""
    trailers = error.trailing_metadata() if hasattr(error, "trailing_metadata") else None
    for key, value in trailers or ():
        if key != _DETAILS_KEY:
            continue
        status = pb.ErrorStatus()
        try:
            status.ParseFromString(value)
        except Exception:  # not ours: no structure
            return None
        for any_ in status.details:
            if any_.type_url == _VIOLATION_TYPE:
                v = pb.FieldViolation()
                any_.Unpack(v)
                return v
    return None


def from_rpc_error(error, keyword_of=None):
    """The DemError of a grpc.RpcError. ``keyword_of(field)`` names the client keyword of a field."""
    code = error.code() if hasattr(error, "code") else None
    message = (error.details() if hasattr(error, "details") else None) or str(error)
    if code == grpc.StatusCode.INVALID_ARGUMENT:
        v = field_violation(error)
        if v is None:
            return InvalidArgument(message)
        keyword = keyword_of(v.field) if keyword_of else None
        return InvalidArgument(message, v.field, v.value, v.allowed, keyword)
    if code == grpc.StatusCode.NOT_FOUND:
        return NotFound(message, code)
    if code in (grpc.StatusCode.PERMISSION_DENIED, grpc.StatusCode.UNAUTHENTICATED):
        return PermissionDenied(message, code)
    if code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED):
        return Unavailable(message, code)
    return DemError(message, code)
