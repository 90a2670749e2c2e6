"""`Client`: tune, sessions (unary `Step` and the `Control` stream) and studies over gRPC."""

from __future__ import annotations

import queue
from typing import Any, Iterator, Optional, Union

import grpc
import numpy as np
from google.protobuf import json_format

from .convert import plant_to_proto, solver_value, spec_to_proto
from .errors import LtrMpcError, from_rpc, invalid
from .types import (
    Controller,
    StepResult,
    StudyProgress,
    StudyReport,
    controller_from_proto,
    report_from_proto,
    step_from_proto,
)
from .v1 import ltrmpc_pb2 as pb
from .v1 import ltrmpc_pb2_grpc as pbg

# As the Rust client: study reports up to 64 MiB.
_MAX_MESSAGE = 64 << 20

# The header naming the session of a call, for a proxy's affinity (as the Rust client's
# `resume::SESSION_HEADER`; nginx: `hash $http_x_ltrmpc_session consistent`).
SESSION_HEADER = "x-ltrmpc-session"


def _channel(url: str, tls_ca) -> grpc.Channel:
    opts = [
        ("grpc.max_receive_message_length", _MAX_MESSAGE),
        ("grpc.max_send_message_length", _MAX_MESSAGE),
    ]
    if url.startswith("unix:"):
        # grpc's default :authority for a unix target is the socket path, which the server's
        # HTTP/2 stack refuses (RST_STREAM): name the host as the Rust client does
        return grpc.insecure_channel(url, options=opts + [("grpc.default_authority", "localhost")])
    if url.startswith("http://"):
        return grpc.insecure_channel(url[len("http://"):].rstrip("/"), options=opts)
    if url.startswith("https://"):
        root = None
        if tls_ca is not None:
            root = tls_ca if isinstance(tls_ca, bytes) else open(tls_ca, "rb").read()
        creds = grpc.ssl_channel_credentials(root_certificates=root)
        return grpc.secure_channel(url[len("https://"):].rstrip("/"), creds, options=opts)
    raise invalid("url", f"expected http://HOST:PORT, https://HOST:PORT or unix:PATH, got {url!r}")


def _values(v, name: str) -> list:
    if v is None:
        return []
    a = np.asarray(v, dtype=float)
    return a.ravel().tolist()


class Client:
    """A connection to an ltrmpc server: `Client("http://127.0.0.1:50051")`, `"https://..."` with
    `tls_ca` (a PEM path or bytes; None = the system roots) or `"unix:/path/sock"`; `token` is
    sent as `authorization: Bearer TOKEN`. Every failure raises `LtrMpcError`."""

    def __init__(self, url: str, token: Optional[str] = None, tls_ca=None, timeout: float = 120.0):
        self.url = url
        self._channel = _channel(url, tls_ca)
        self._stub = pbg.LtrMpcStub(self._channel)
        self._metadata = (("authorization", f"Bearer {token}"),) if token else ()
        self.timeout = timeout

    def close(self) -> None:
        """Close the channel."""
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _session_metadata(self, session_id: Optional[str]) -> tuple:
        return self._metadata + (((SESSION_HEADER, session_id),) if session_id else ())

    def _call(self, rpc: str, request, timeout: Optional[float] = None, session: Optional[str] = None):
        try:
            return getattr(self._stub, rpc)(
                request, metadata=self._session_metadata(session), timeout=timeout or self.timeout
            )
        except grpc.RpcError as e:
            raise from_rpc(e) from None

    def tune(self, plant: Any, spec: Any) -> Controller:
        """Tune `spec` (a `Spec`, a proto-JSON dict or a `TuningSpec`) on `plant` (see `Plant`)."""
        req = pb.TuneRequest(plant=plant_to_proto(plant), spec=spec_to_proto(spec))
        return controller_from_proto(self._call("Tune", req), req.spec)

    def controller(self, controller_id: str) -> Controller:
        """A stored controller by id (`GetController`)."""
        resp = self._call("GetController", pb.GetControllerRequest(controller_id=controller_id))
        return controller_from_proto(resp)

    def session(
        self,
        controller: Union[Controller, str],
        solver: Any = "unconstrained_ls",
        initial_state=None,
        previous_input=None,
    ) -> "Session":
        """Open a session (a context manager that closes it); `solver` by name or enum value."""
        cid = controller.id if isinstance(controller, Controller) else controller
        req = pb.OpenSessionRequest(
            controller_id=cid,
            solver=solver_value(solver),
            initial_state=_values(initial_state, "initial_state"),
            previous_input=_values(previous_input, "previous_input"),
        )
        return Session(self, self._call("OpenSession", req).session_id)

    def resume(self, session_id: str) -> "Session":
        """Reopen a persisted session (`OpenSessionRequest.resume_from`; the servers run with
        `--persist-sessions-every K`) on this server or any sharing its store, under its id. The
        session's `sequence` is then the last step the server holds (`next_sequence - 1`) and
        `last_step` that step's answer (None before the first step): send again the steps after
        `sequence` you had sent, then continue (docs/operations.md, "Failover, for client
        authors")."""
        req = pb.OpenSessionRequest(resume_from=session_id)
        resp = self._call("OpenSession", req, session=session_id)
        s = Session(self, resp.session_id)
        s.sequence = resp.next_sequence - 1
        s.last_step = step_from_proto(resp.last_step) if resp.HasField("last_step") else None
        return s

    def study(
        self,
        controller: Union[Controller, str],
        tracking: Any = None,
        prediction: Any = None,
        ltr: Any = None,
        timeout: Optional[float] = 600.0,
    ) -> "Study":
        """Start a study of one kind (a proto message or a dict in the proto's JSON form, e.g.
        `tracking={"solvers": ["SOLVER_UNCONSTRAINED_LS"], "duration": 20}`); iterate the
        returned `Study` for its progress, then read `.report` (or call `.result()`)."""
        cid = controller.id if isinstance(controller, Controller) else controller
        req = pb.StudyRequest(controller_id=cid)
        given = [(k, v) for k, v in (("tracking", tracking), ("prediction", prediction), ("ltr", ltr)) if v is not None]
        if len(given) != 1:
            raise invalid("kind", f"give exactly one of tracking, prediction, ltr (got {len(given)})")
        kind, value = given[0]
        target = getattr(req, kind)
        try:
            if isinstance(value, dict):
                json_format.ParseDict(value, target)
            else:
                target.CopyFrom(value)
            target.SetInParent()
        except (json_format.ParseError, TypeError) as e:
            raise invalid(kind, str(e)) from None
        stream = self._stub.Study(req, metadata=self._metadata, timeout=timeout)
        return Study(stream)


class Session:
    """An open session: `.step(y, reference=..., applied_input=...)` per sample (sequence numbers
    kept here), `.control()` for the bidirectional stream, `.close()` (or `with`). Its calls carry
    its id in the `x-ltrmpc-session` header. `last_step`: a resumed session's last persisted
    answer (`Client.resume`), else None."""

    def __init__(self, client: Client, session_id: str):
        self.client = client
        self.id = session_id
        self.sequence = 0
        self.closed = False
        self.last_step: Optional[StepResult] = None

    def _request(self, y, reference, applied_input, solver) -> pb.StepRequest:
        return pb.StepRequest(
            session_id=self.id,
            sequence=self.sequence + 1,
            y_measured=_values(y, "y"),
            reference=_values(reference, "reference"),
            applied_input=_values(applied_input, "applied_input"),
            solver=solver_value(solver),
        )

    def step(self, y, reference=None, applied_input=None, solver=None) -> StepResult:
        """One step: measured `y` (l values), `reference` (p values held, or an N×p preview
        r(k+1..k+N)), optionally the input really applied at the previous sample."""
        resp = self.client._call(
            "Step", self._request(y, reference, applied_input, solver), session=self.id
        )
        self.sequence = resp.sequence
        return step_from_proto(resp)

    def control(self) -> "Control":
        """The `Control` stream of this session (its end closes the session on the server)."""
        return Control(self)

    def close(self) -> None:
        """Close the session (once; a session a Control stream closed is left alone)."""
        if not self.closed:
            self.closed = True
            self.client._call(
                "CloseSession", pb.CloseSessionRequest(session_id=self.id), session=self.id
            )

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        if not self.closed:
            try:
                self.close()
            except LtrMpcError:
                if exc[0] is None:
                    raise


_END = object()


class Control:
    """The bidirectional `Control` stream of a session: `.step(...)` sends one request and waits
    for its answer. A context manager; leaving it ends the stream, which closes the session."""

    def __init__(self, session: Session):
        self.session = session
        self._requests: "queue.Queue" = queue.Queue()
        self._failed = False
        self._responses = session.client._stub.Control(
            iter(self._requests.get, _END),
            metadata=session.client._session_metadata(session.id),
        )

    def step(self, y, reference=None, applied_input=None, solver=None) -> StepResult:
        """As `Session.step`, over the stream."""
        self._requests.put(self.session._request(y, reference, applied_input, solver))
        try:
            resp = next(self._responses)
        except grpc.RpcError as e:
            # a refused step ends the stream and leaves the session open (the proto's Control)
            self._failed = True
            raise from_rpc(e) from None
        except StopIteration:
            raise LtrMpcError(grpc.StatusCode.UNAVAILABLE, "the Control stream ended") from None
        self.session.sequence = resp.sequence
        return step_from_proto(resp)

    def close(self) -> None:
        """End the stream: the server closes the session, unless it ended the stream itself on a
        refused step (then the session stays open for `Session.step` or a new stream)."""
        self._requests.put(_END)
        if not self._failed:
            self.session.closed = True
        try:
            for _ in self._responses:
                pass
        except grpc.RpcError:
            pass

    def __enter__(self) -> "Control":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Study:
    """A running study: iterating yields `StudyProgress`; then `.report` is the `StudyReport`."""

    def __init__(self, stream):
        self._stream = stream
        self.report: Optional[StudyReport] = None

    def __iter__(self) -> Iterator[StudyProgress]:
        try:
            for update in self._stream:
                which = update.WhichOneof("update")
                if which == "progress":
                    yield StudyProgress(update.progress.fraction, update.progress.stage)
                elif which == "report":
                    self.report = report_from_proto(update.report)
        except grpc.RpcError as e:
            raise from_rpc(e) from None
        if self.report is None:
            raise LtrMpcError(grpc.StatusCode.UNKNOWN, "the study stream ended without a report")

    def result(self) -> StudyReport:
        """Wait for the report (progress discarded)."""
        for _ in self:
            pass
        return self.report  # type: ignore[return-value]  # __iter__ raised if none came

    def cancel(self) -> None:
        """Drop the stream (the server cancels the study)."""
        self._stream.cancel()
