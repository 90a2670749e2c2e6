"""Python client of the ltrmpc service (loop-shaping-tuned output-feedback MPC over gRPC).

    import ltrmpc
    with ltrmpc.Client("http://127.0.0.1:50051") as client:
        ctrl = client.tune((A, B, C), ltrmpc.Spec(0.06, 50, 1e-3, ltrmpc.LoopShaping(0.9)))
        with client.session(ctrl) as s:
            u = s.step(y, reference=[1.0, 0.0]).u
"""

from .client import Client, Control, Session, Study
from .convert import Kalman, LoopShaping, Plant, Spec, TransferMatrix
from .errors import LtrMpcError
from .runner import NumpyController
from .types import (
    Controller,
    Diagnostics,
    FirstMove,
    SolveInfo,
    StepResult,
    StudyProgress,
    StudyReport,
)
from .v1 import ltrmpc_pb2 as pb

__all__ = [
    "Client", "Control", "Controller", "Diagnostics", "FirstMove", "Kalman", "LoopShaping",
    "LtrMpcError", "NumpyController", "Plant", "Session", "SolveInfo", "Spec", "StepResult",
    "Study", "StudyProgress", "StudyReport", "TransferMatrix", "pb",
]
