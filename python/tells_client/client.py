"""The coordinator's client API (tells.v1.Tells) over gRPC, as plain Python values."""

import json
import math
import os
import struct

import grpc

from tells.v1 import tells_pb2, tells_pb2_grpc

try:  # pandas is optional: tables are DataFrames when it is there, lists of dicts otherwise
    import pandas
except ImportError:  # pragma: no cover - depends on the machine
    pandas = None

_ROLES = {tells_pb2.ROLE_ALICE: "alice", tells_pb2.ROLE_BOB: "bob", tells_pb2.ROLE_OBSERVER: "observer"}
_JOB_STATES = {tells_pb2.JOB_STATE_BLOCKED: "blocked", tells_pb2.JOB_STATE_PENDING: "pending",
               tells_pb2.JOB_STATE_LEASED: "running", tells_pb2.JOB_STATE_DONE: "done",
               tells_pb2.JOB_STATE_FAILED: "failed", tells_pb2.JOB_STATE_CANCELLED: "cancelled"}
_ACTIONS = ["up", "right", "down", "left", "stay"]
_PAGE = 10000  # jobs per Results call: the coordinator's most
# The fields only Alices have (`tells fields`): a Bob's or an observer's row shows his
# Alice's, as `tells results` does, so that followers group by her beta.
ALICE_FIELDS = ("regularizer", "beta", "init_std", "info_in_return", "iw_clip", "base_policy")


class TellsError(Exception):
    """A call the coordinator refused or could not answer; `code` is the gRPC status code."""

    def __init__(self, what, error):
        self.code = error.code()
        super().__init__(f"{what}: {error.details()} ({self.code.name})")


def _sweep_ref(sweep, message):
    """An id (int, or digits) or a name, into a SweepRef-shaped message."""
    if isinstance(sweep, int) or (isinstance(sweep, str) and sweep.isdigit()):
        message.sweep_id = int(sweep)
    else:
        message.name = str(sweep)
    return message


def _state_name(state):
    return tells_pb2.SweepState.Name(state).removeprefix("SWEEP_STATE_").lower()


def _sweep(s):
    c = s.counts
    return {"id": s.id, "name": s.name, "state": _state_name(s.state), "priority": s.priority,
            "counts": {"blocked": c.blocked, "pending": c.pending, "running": c.leased, "done": c.done,
                       "failed": c.failed, "cancelled": c.cancelled, "total": c.total},
            "progress": s.progress, "eta_seconds": s.eta_seconds if s.state == tells_pb2.SWEEP_STATE_RUNNING else 0.0,
            "reused": s.reused, "created_unix_ms": s.created_unix_ms}


def _shortest(value):
    """A stored curve point (a 32-bit float) as the CLI prints it: the shortest decimal
    that reads back as the same float."""
    single = struct.unpack("f", struct.pack("f", value))[0]
    for digits in range(1, 10):
        text = "%.*g" % (digits, single)
        if struct.unpack("f", struct.pack("f", float(text)))[0] == single:
            return float(text)
    return single


def _row(job):
    """One job: its id, role, state, its Alice's job (a follower's), its configuration's
    scalar fields as stored, and its metrics."""
    config = json.loads(job.config_json) if job.config_json else {}
    row = {"job": job.id, "role": _ROLES.get(job.role, "unknown"), "state": _JOB_STATES.get(job.state, "unknown")}
    if job.role != tells_pb2.ROLE_ALICE:
        row["alice_job"] = job.alice_job
    for key, value in config.items():
        if key not in row and not isinstance(value, (dict, list)) and key != "map":
            row[key] = value
    row["verified"] = job.verified
    row["metrics"] = dict(sorted(job.metrics.items()))
    return row


def _group(rows, by):
    """Mean and sample std of each metric over the finished rows of each group, computed
    as `tells results --group-by` computes them (in job order, two passes)."""
    groups = {}
    for r in rows:
        if r["state"] == "done":
            groups.setdefault(tuple(str(r.get(f, "")) for f in by), []).append(r)
    out = []
    for key in sorted(groups):
        members = groups[key]
        g = {f: members[0].get(f) for f in by}
        g["n"] = len(members)
        values = {}
        for r in members:
            for m, v in r["metrics"].items():
                values.setdefault(m, []).append(v)
        for m in sorted(values):
            vs = values[m]
            mean = 0.0
            for v in vs:
                mean += v
            mean /= len(vs)
            var = 0.0
            for v in vs:
                var += (v - mean) * (v - mean)
            g[m] = {"mean": mean, "std": math.sqrt(var / (len(vs) - 1)) if len(vs) > 1 else 0.0}
        out.append(g)
    return out


def _table(records, flatten):
    if pandas is None:
        return records
    return pandas.DataFrame([flatten(r) for r in records])


class Client:
    """A coordinator's client API. `address` defaults to TELLS_COORDINATOR (else
    127.0.0.1:7070), `token` to TELLS_TOKEN; `tls_ca` (a PEM file) turns TLS on. Every
    call has a deadline of `timeout` seconds; a refused call raises TellsError."""

    def __init__(self, address=None, token=None, *, tls_ca=None, timeout=30.0):
        address = address or os.environ.get("TELLS_COORDINATOR", "127.0.0.1:7070")
        self._token = token if token is not None else os.environ.get("TELLS_TOKEN", "")
        self._timeout = timeout
        options = [("grpc.max_receive_message_length", 256 << 20)]
        if tls_ca:
            with open(tls_ca, "rb") as f:
                channel = grpc.secure_channel(address, grpc.ssl_channel_credentials(f.read()), options)
        else:
            channel = grpc.insecure_channel(address, options)
        self._channel = channel
        self._stub = tells_pb2_grpc.TellsStub(channel)

    def close(self):
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _call(self, what, method, request, timeout=None):
        metadata = [("authorization", "Bearer " + self._token)] if self._token else []
        try:
            return method(request, timeout=timeout or self._timeout, metadata=metadata)
        except grpc.RpcError as e:
            raise TellsError(what, e) from None

    def sweeps(self):
        """Every sweep: id, name, state, priority, counts, progress, ETA."""
        return [_sweep(s) for s in self._call("sweeps", self._stub.List, tells_pb2.ListRequest()).sweeps]

    def status(self, sweep):
        """One sweep's summary (by id or name)."""
        page = _sweep_ref(sweep, tells_pb2.SweepPage(max_jobs=1))
        return _sweep(self._call("status", self._stub.Status, page).sweep)

    def submit(self, path, priority=0):
        """Submits a sweep file (with the map files its `game:` names beside it); returns
        the sweeps it made."""
        from tells_client.upload import submit_request

        reply = self._call("submit", self._stub.Submit, submit_request(path, priority))
        return [_sweep(s) for s in reply.sweeps]

    def cancel(self, sweep):
        return _sweep(self._call("cancel", self._stub.Cancel, _sweep_ref(sweep, tells_pb2.SweepRef())).sweep)

    def jobs(self, sweep):
        """Every job of a sweep with its metrics (page by page), as rows (see results)."""
        rows, after = [], 0
        while True:
            page = _sweep_ref(sweep, tells_pb2.SweepPage(after_job=after, max_jobs=_PAGE))
            reply = self._call("results", self._stub.Results, page, timeout=max(self._timeout, 120))
            rows += [_row(j) for j in reply.jobs]
            if not reply.more or not reply.jobs:
                break
            after = reply.jobs[-1].id
        alices = {r["job"]: r for r in rows if r["role"] == "alice"}
        for r in rows:
            alice = alices.get(r.get("alice_job"), {})
            for f in ALICE_FIELDS:
                if r["role"] != "alice":
                    r[f] = alice.get(f)
        return rows

    def results(self, sweep, group_by=None):
        """A sweep's jobs, one row each (job, role, state, alice_job, their configuration
        as stored (a follower's defaults left out, his Alice's fields in), verified,
        metrics), or with group_by (field names) one row per group
        of finished jobs with n and each metric's mean and std. A pandas DataFrame when
        pandas is installed (metrics as columns; `<metric>_mean`/`_std` when grouped),
        else a list of dicts."""
        rows = self.jobs(sweep)
        if not group_by:
            return _table(rows, lambda r: {**{k: v for k, v in r.items() if k != "metrics"}, **r["metrics"]})
        by = [group_by] if isinstance(group_by, str) else list(group_by)

        def flatten(g):
            flat = {k: v for k, v in g.items() if not isinstance(v, dict)}
            for m, s in g.items():
                if isinstance(s, dict):
                    flat[m + "_mean"], flat[m + "_std"] = s["mean"], s["std"]
            return flat

        return _table(_group(rows, by), flatten)

    def curves(self, job):
        """A job's learning curves: {name: [values]} as `tells curves --format json`
        gives them (a DataFrame with pandas)."""
        reply = self._call("curves", self._stub.Curves, tells_pb2.JobRef(job_id=job), timeout=60)
        curves = {c.name: [_shortest(v) for v in c.values] for c in reply.curves}
        if pandas is None:
            return curves
        return pandas.DataFrame({k: pandas.Series(v) for k, v in curves.items()})

    def policy(self, job):
        """An Alice's frozen policy as `tells policy --format json` gives it:
        pi[goal][state][action] = p(a|s,g)."""
        p = self._call("policy", self._stub.Policy, tells_pb2.JobRef(job_id=job), timeout=60).policy
        states = p.width * p.height * p.holdings
        pi = [[list(p.pi[(g * states + s) * 5:(g * states + s) * 5 + 5]) for s in range(states)]
              for g in range(len(p.goals))]
        return {"game": p.game, "width": p.width, "height": p.height, "holdings": p.holdings,
                "goals": list(p.goals), "actions": list(_ACTIONS), "digest": p.digest, "pi": pi, "job": job}

    def watch(self, sweep, interval_ms=500):
        """Yields the sweep's summary every interval until it ends."""
        request = tells_pb2.WatchRequest(sweep=_sweep_ref(sweep, tells_pb2.SweepRef()), interval_ms=interval_ms)
        metadata = [("authorization", "Bearer " + self._token)] if self._token else []
        try:
            for s in self._stub.Watch(request, metadata=metadata, timeout=7 * 24 * 3600):
                yield _sweep(s)
        except grpc.RpcError as e:
            raise TellsError("watch", e) from None

    def workers(self):
        reply = self._call("workers", self._stub.Workers, tells_pb2.WorkersRequest())
        return [{"id": w.id, "name": w.name, "slots": w.slots, "running": w.running, "completed": w.completed,
                 "state": tells_pb2.WorkerState.Name(w.state).removeprefix("WORKER_STATE_").lower(),
                 "last_seen_unix_ms": w.last_seen_unix_ms} for w in reply.workers]
