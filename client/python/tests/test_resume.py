"""`Client.resume`: a persisted session continued on another server process after a SIGKILL, by the
protocol of docs/operations.md ("Failover, for client authors"): resume, send again the steps the
server lacks (answers bit-for-bit as before), continue (answers bit-for-bit an uninterrupted
session's)."""

import numpy as np

import ltrmpc
from conftest import Server, quadrotor_plant, quadrotor_spec

STEPS = 12


def inputs(k: int):
    """The measurement and reference of step k (1-based)."""
    t = 0.06 * k
    return [0.05 * np.sin(t * (0.7 + 0.1 * i)) for i in range(4)], [np.sin(0.3 * t), 0.5]


def same(a: ltrmpc.StepResult, b: ltrmpc.StepResult) -> bool:
    return (
        a.sequence == b.sequence
        and np.array_equal(a.u, b.u)
        and np.array_equal(a.state_estimate, b.state_estimate)
    )


def test_a_session_resumes_on_a_new_server_after_a_sigkill(tmp_path):
    every = 3
    first = Server(tmp_path, "--persist-sessions-every", str(every))
    try:
        with ltrmpc.Client(first.url) as c:
            ctrl = c.tune(quadrotor_plant(), quadrotor_spec())
            with c.session(ctrl, solver="unconstrained_clipped") as s:
                reference = [s.step(*inputs(k)) for k in range(1, STEPS + 1)]
            s = c.session(ctrl, solver="unconstrained_clipped")
            stream = s.control()
            answered = [stream.step(*inputs(k)) for k in range(1, 6)]
            sid = s.id
            # Killed with the stream open (closing it would persist step 5 with the close).
            first.proc.kill()
            first.proc.wait()
    finally:
        first.proc.kill()
        first.proc.wait()
    # The same store (the data directory) under a new process, as a replica on a shared store.
    second = Server(tmp_path, "--persist-sessions-every", str(every))
    try:
        with ltrmpc.Client(second.url) as c:
            r = c.resume(sid)
            # Persisted after every third step (before its answer): step 3 is the last it holds.
            assert r.id == sid and r.sequence == 3, r.sequence
            assert r.last_step is not None and same(r.last_step, answered[2])
            with r.control() as stream:
                # Steps 4 and 5 again: the server lacks them; their answers are the ones we had.
                for k in range(r.sequence + 1, len(answered) + 1):
                    assert same(stream.step(*inputs(k)), answered[k - 1]), k
                rest = [stream.step(*inputs(k)) for k in range(len(answered) + 1, STEPS + 1)]
            for got, want in zip(answered + rest, reference):
                assert same(got, want), got.sequence
            assert max(np.abs(x.u).max() for x in rest) > 1e-3, "the answers are not trivially 0"
            # A session the store never held is not resumable.
            try:
                c.resume("0" * 32)
                raise AssertionError("an unknown session resumed")
            except ltrmpc.LtrMpcError as e:
                assert e.code.name == "NOT_FOUND", e
    finally:
        second.stop()
