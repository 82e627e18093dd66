#!/usr/bin/env python3
"""shellmesh_client: a client of shelld (the shellmesh HTTP daemon), Python standard library
only (urllib, json), for asset pipelines whose Python has no pip (Blender, Houdini, Maya).

As a module:

    import shellmesh_client as sc
    job = sc.submit("http://127.0.0.1:8080", "bunny.obj", {"layers": 2})
    for ev in sc.events("http://127.0.0.1:8080", job["id"]):
        print(ev.event, ev.data)              # parsed SSE events, data already JSON-decoded
    sc.wait("http://127.0.0.1:8080", job["id"])          # the final job; JobFailed if not
    sc.download("http://127.0.0.1:8080", job["id"], "bunny.vtu")   # format from the name

Every function also takes token= (bearer token) and timeout= (seconds per request). Errors
are exceptions carrying the problem document (RFC 9457) of the daemon: ProblemError (an
HTTP error answer), JobFailed (the job failed or was canceled), Unreachable (no answer).
Submissions that get 503 (queue full) are retried after Retry-After, a few times.

As a command (same exit status as a local `shellmesh` run):

    python3 shellmesh_client.py --server URL INPUT -o OUTPUT [--param k=v ...]
"""
import json
import os
import signal
import ssl
import sys
import time
import urllib.error
import urllib.parse
import urllib.request

# Content-Type of an upload by file extension (shelld also sniffs application/octet-stream).
MEDIA_TYPES = {
    ".drc": "application/x-draco",
    ".obj": "model/obj",
    ".stl": "model/stl",
    ".ply": "model/x-ply",
    ".off": "model/x-off",
}
# Result format of an output file name, as `shellmesh -o` picks it.
RESULT_FORMATS = {".msh": "msh", ".vtu": "vtu", ".vtk": "vtk", ".mesh": "mesh", ".node": "node"}

# The CLI's exit statuses (README, "CLI: shellmesh").
EXIT_OK, EXIT_USAGE, EXIT_INPUT, EXIT_REFUSED = 0, 2, 3, 4
EXIT_OUTPUT, EXIT_INTERNAL, EXIT_INVALID, EXIT_CANCELED = 5, 6, 7, 130
# core status names (they close a failed job's detail, "... (SM_EPARSE)") -> exit status
_STATUS_EXIT = {
    "SM_EINVAL": EXIT_USAGE, "SM_EIO": EXIT_INPUT, "SM_EPARSE": EXIT_INPUT,
    "SM_EFORMAT": EXIT_INPUT, "SM_ELIMIT": EXIT_INPUT, "SM_EEMPTY": EXIT_REFUSED,
    "SM_ENONFINITE": EXIT_REFUSED, "SM_EINDEX": EXIT_REFUSED, "SM_EDEGENERATE": EXIT_REFUSED,
    "SM_ENONMANIFOLD": EXIT_REFUSED, "SM_EOPEN": EXIT_REFUSED,
    "SM_ENONORIENTABLE": EXIT_REFUSED, "SM_ECANCELED": EXIT_CANCELED,
    "SM_EINVALIDSHELL": EXIT_INVALID,
}
PROBLEM_PREFIX = "urn:shellmesh:problem:"
# https: the ssl.SSLContext every request uses (None: the system's CAs), e.g.
# shellmesh_client.SSL_CONTEXT = ssl.create_default_context(cafile="ca.pem")
SSL_CONTEXT = None


class ShellmeshError(Exception):
    """Base class. .problem is the daemon's problem document (a dict) or None."""

    def __init__(self, message, problem=None):
        super().__init__(message)
        self.problem = problem

    @property
    def slug(self):
        t = (self.problem or {}).get("type", "")
        return t[len(PROBLEM_PREFIX):] if t.startswith(PROBLEM_PREFIX) else ""

    @property
    def exit_code(self):
        return exit_code_for(self.problem)


class ProblemError(ShellmeshError):
    """An HTTP error answer; .status is its status code."""

    def __init__(self, status, problem, retry_after=None):
        detail = (problem or {}).get("detail") or (problem or {}).get("title") or ""
        super().__init__("HTTP %d: %s" % (status, detail), problem)
        self.status = status
        self.retry_after = retry_after


class JobFailed(ShellmeshError):
    """The job ended failed or canceled; .job is its last status object."""

    def __init__(self, job):
        err = job.get("error") or {}
        if job.get("status") == "canceled":
            err = err or {"type": PROBLEM_PREFIX + "job-canceled", "status": 409,
                          "title": "Job was canceled", "detail": "job %s was canceled" % job.get("id")}
        super().__init__("job %s %s: %s" % (job.get("id"), job.get("status"),
                                             err.get("detail", "")), err)
        self.job = job


class Unreachable(ShellmeshError):
    """No HTTP answer at all (refused, timed out, name not resolved)."""


def exit_code_for(problem):
    """The exit status a local `shellmesh` run would have had for this problem document."""
    if not problem:
        return EXIT_INTERNAL
    t = problem.get("type", "")
    slug = t[len(PROBLEM_PREFIX):] if t.startswith(PROBLEM_PREFIX) else ""
    detail = problem.get("detail", "")
    if slug in ("invalid-parameters", "malformed-json", "bad-request", "malformed-multipart",
                "unauthorized", "method-not-allowed", "not-found"):
        return EXIT_USAGE
    if slug in ("too-large", "unsupported-media-type", "length-required"):
        return EXIT_INPUT
    if slug == "invalid-shell":
        return EXIT_INVALID
    if slug == "job-canceled":
        return EXIT_CANCELED
    if slug == "invalid-mesh":
        if detail.endswith(")") and "(SM_" in detail:
            name = detail[detail.rindex("(SM_") + 1:-1]
            if name in _STATUS_EXIT:
                return _STATUS_EXIT[name]
        return EXIT_REFUSED if detail.startswith("the mesh was refused") else EXIT_INPUT
    return EXIT_INTERNAL


class Event:
    """One Server-Sent Event: .event (name), .id (int or None), .data (parsed JSON)."""

    def __init__(self, event, id_, data):
        self.event, self.id, self.data = event, id_, data

    def __repr__(self):
        return "Event(%r, %r, %r)" % (self.event, self.id, self.data)


def _headers(token, extra=None):
    h = {"Accept": "application/json"}
    if token:
        h["Authorization"] = "Bearer " + token
    h.update(extra or {})
    return h


def _problem_of(e):
    try:
        body = e.read()
        doc = json.loads(body.decode("utf-8"))
        if isinstance(doc, dict):
            return doc
    except Exception:  # noqa: BLE001 - any unreadable body: no document
        pass
    return {"status": e.code, "title": str(e.reason), "detail": "HTTP %d %s" % (e.code, e.reason)}


def _open(req, timeout):
    """urlopen that turns every failure into ProblemError or Unreachable."""
    try:
        return urllib.request.urlopen(req, timeout=timeout, context=SSL_CONTEXT)
    except urllib.error.HTTPError as e:
        raise ProblemError(e.code, _problem_of(e), e.headers.get("Retry-After")) from None
    except (urllib.error.URLError, OSError) as e:
        reason = getattr(e, "reason", e)
        raise Unreachable("cannot reach %s: %s" % (req.full_url, reason)) from None


def _url(server, path, query=None):
    u = server.rstrip("/") + path
    if query:
        u += "?" + urllib.parse.urlencode(query)
    return u


def _param_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def submit(server, mesh, params=None, token=None, timeout=60, retries=5, media_type=None):
    """Uploads a mesh (a file path, or bytes with media_type) with parameters (a dict of the
    job parameters, e.g. {"layers": 2, "format": "vtu"}); returns the job object (202).
    A 503 answer is retried after its Retry-After (at most `retries` times)."""
    if isinstance(mesh, (bytes, bytearray)):
        body = bytes(mesh)
        ct = media_type or "application/octet-stream"
    else:
        with open(mesh, "rb") as f:
            body = f.read()
        ct = media_type or MEDIA_TYPES.get(os.path.splitext(mesh)[1].lower(),
                                           "application/octet-stream")
    query = {k: _param_value(v) for k, v in (params or {}).items()}
    for attempt in range(retries + 1):
        req = urllib.request.Request(_url(server, "/shell", query), data=body, method="POST",
                                     headers=_headers(token, {"Content-Type": ct}))
        try:
            with _open(req, timeout) as r:
                return json.loads(r.read().decode("utf-8"))
        except ProblemError as e:
            if e.status != 503 or attempt == retries:
                raise
            wait_s = _retry_after(e)
            time.sleep(wait_s)
    raise AssertionError("unreachable")


def _retry_after(e):
    # shelld sends Retry-After (2..30 s) with every 503
    h = e.retry_after
    try:
        return max(0.1, min(float(h), 60.0)) if h else 2.0
    except ValueError:
        return 2.0


def job(server, job_id, token=None, timeout=30):
    """The job's status object (GET /jobs/{id})."""
    req = urllib.request.Request(_url(server, "/jobs/" + job_id), headers=_headers(token))
    with _open(req, timeout) as r:
        return json.loads(r.read().decode("utf-8"))


def cancel(server, job_id, token=None, timeout=30):
    """DELETE /jobs/{id}: cancels a queued or running job (deletes a finished one)."""
    req = urllib.request.Request(_url(server, "/jobs/" + job_id), method="DELETE",
                                 headers=_headers(token))
    with _open(req, timeout) as r:
        r.read()
        return r.status


def events(server, job_id, token=None, timeout=60, last_event_id=None):
    """Iterator of the job's Server-Sent Events (Event objects) until its final event
    (succeeded, failed or canceled). A dropped stream is resumed with Last-Event-ID."""
    last = last_event_id
    reconnects = 0
    while True:
        extra = {"Accept": "text/event-stream"}
        if last is not None:
            extra["Last-Event-ID"] = str(last)
        req = urllib.request.Request(_url(server, "/jobs/%s/events" % job_id),
                                     headers=_headers(token, extra))
        final = False
        try:
            with _open(req, timeout) as r:
                name, eid, data = "message", None, []
                for raw in r:
                    line = raw.decode("utf-8").rstrip("\r\n")
                    if not line:
                        if data or eid is not None:
                            text = "\n".join(data)
                            try:
                                payload = json.loads(text) if text else None
                            except ValueError:
                                payload = text
                            if eid is not None:
                                last = eid
                            ev = Event(name, eid, payload)
                            yield ev
                            if name in ("succeeded", "failed", "canceled"):
                                final = True
                                return
                        name, eid, data = "message", None, []
                        continue
                    if line.startswith(":"):
                        continue
                    field, _, value = line.partition(":")
                    value = value[1:] if value.startswith(" ") else value
                    if field == "event":
                        name = value
                    elif field == "data":
                        data.append(value)
                    elif field == "id":
                        try:
                            eid = int(value)
                        except ValueError:
                            eid = None
        except (OSError, Unreachable):
            if final:
                return
            reconnects += 1
            if reconnects > 5:
                raise
            time.sleep(0.5)
            continue
        if final:
            return
        # the stream ended before a final event: resume
        reconnects += 1
        if reconnects > 5:
            raise ShellmeshError("event stream of job %s ended without a final event" % job_id)
        time.sleep(0.2)


def wait(server, job_id, token=None, timeout=None, on_event=None):
    """Follows the events until the job ends; returns its final status object, or raises
    JobFailed (failed / canceled). on_event(Event) is called for each event; timeout bounds
    the whole wait (seconds; None = no bound)."""
    deadline = None if timeout is None else time.monotonic() + timeout
    for ev in events(server, job_id, token=token):
        if on_event:
            on_event(ev)
        if deadline is not None and time.monotonic() > deadline:
            raise ShellmeshError("job %s not finished after %s s" % (job_id, timeout))
        if ev.event in ("succeeded", "failed", "canceled"):
            break
    j = job(server, job_id, token=token)
    if j.get("status") != "succeeded":
        raise JobFailed(j)
    return j


def download(server, job_id, path, format=None, token=None, timeout=300):
    """Writes the job's result to path, in `format` (msh, msh-ascii, vtu, vtk, mesh, node,
    ele) or the one the file name says (.node also writes the .ele beside it)."""
    if format is None:
        format = RESULT_FORMATS.get(os.path.splitext(path)[1].lower())
        if format is None:
            raise ValueError("%s: unknown result format (use .msh .vtu .vtk .mesh .node)" % path)
    targets = [(format, path)]
    if format == "node":
        targets.append(("ele", os.path.splitext(path)[0] + ".ele"))
    for fmt, out in targets:
        req = urllib.request.Request(_url(server, "/jobs/%s/result" % job_id, {"format": fmt}),
                                     headers=_headers(token, {"Accept": "*/*"}))
        tmp = out + ".part"
        with _open(req, timeout) as r, open(tmp, "wb") as f:
            while True:
                b = r.read(1 << 16)
                if not b:
                    break
                f.write(b)
        os.replace(tmp, out)
    return path


def _parse_param(s):
    if "=" not in s:
        raise ValueError("--param wants k=v, got %r" % s)
    k, v = s.split("=", 1)
    return k.strip(), v


def _progress(quiet):
    tty = sys.stderr.isatty()
    state = {"stage": None, "pct": -1, "t0": time.monotonic()}

    def on_event(ev):
        if quiet or ev.event != "progress" or not isinstance(ev.data, dict):
            return
        stage = ev.data.get("stage", "?")
        pct = int(round(100 * float(ev.data.get("fraction", 0))))
        same = stage == state["stage"]
        if tty:
            if same and pct == state["pct"]:
                return
            if not same and state["stage"]:
                sys.stderr.write("\n")
            bar = "#" * (pct * 30 // 100) + "-" * (30 - pct * 30 // 100)
            sys.stderr.write("\r%-12s [%s] %3d%%  %6.2f s" % (stage, bar, pct,
                                                              time.monotonic() - state["t0"]))
        elif not (same and (pct // 25 == state["pct"] // 25 and pct != 100 or pct == state["pct"])):
            sys.stderr.write("progress: %s %d%% (%.2f s)\n" % (stage, pct,
                                                               time.monotonic() - state["t0"]))
        sys.stderr.flush()
        state["stage"], state["pct"] = stage, pct

    return on_event


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(description="Run a shellmesh job on shelld: upload INPUT, "
                                 "follow its progress, download the tet mesh to OUTPUT.")
    ap.add_argument("input", metavar="INPUT", help=".obj .off .ply .stl .drc")
    ap.add_argument("-o", "--output", required=True, help=".msh .vtu .vtk .mesh .node")
    ap.add_argument("--server", required=True, help="e.g. http://127.0.0.1:8080")
    ap.add_argument("--param", action="append", default=[], metavar="K=V",
                    help="job parameter, e.g. layers=2 (repeatable)")
    ap.add_argument("--token", help="bearer token")
    ap.add_argument("--token-file", help="file whose first line is the bearer token")
    ap.add_argument("--cacert", help="https: PEM file of the CA (or certificate) to trust")
    ap.add_argument("-d", "--diagnostics", help="write the job's diagnostics JSON here")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    a = ap.parse_args(argv)
    token = a.token
    global SSL_CONTEXT
    if a.cacert:
        try:
            SSL_CONTEXT = ssl.create_default_context(cafile=a.cacert)
        except (OSError, ssl.SSLError) as e:
            print("shellmesh_client: --cacert: %s" % e, file=sys.stderr)
            return EXIT_USAGE
    if a.token_file:
        try:
            with open(a.token_file) as f:
                token = f.readline().strip()
        except OSError as e:
            print("shellmesh_client: --token-file: %s" % e, file=sys.stderr)
            return EXIT_USAGE
    try:
        params = dict(_parse_param(p) for p in a.param)
    except ValueError as e:
        print("shellmesh_client: %s" % e, file=sys.stderr)
        return EXIT_USAGE
    ext = os.path.splitext(a.output)[1].lower()
    if ext not in RESULT_FORMATS:
        print("shellmesh_client: %s: unknown output format (use .msh .vtu .vtk .mesh .node)"
              % a.output, file=sys.stderr)
        return EXIT_USAGE
    if not os.path.isfile(a.input):
        print("shellmesh_client: %s: no such file" % a.input, file=sys.stderr)
        return EXIT_INPUT
    params.setdefault("format", RESULT_FORMATS[ext])
    # Ctrl-C (and SIGTERM) cancel the remote job, also where SIGINT came in ignored (a
    # background job of a shell script)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    jid = None
    try:
        j = submit(a.server, a.input, params, token=token)
        jid = j["id"]
        on_event = _progress(a.quiet)
        try:
            final = wait(a.server, jid, token=token, on_event=on_event)
        finally:
            if not a.quiet and sys.stderr.isatty():
                sys.stderr.write("\n")
        download(a.server, jid, a.output, token=token)
        if a.diagnostics:
            with open(a.diagnostics, "w") as f:
                json.dump(final.get("diagnostics"), f)
                f.write("\n")
        if not a.quiet:
            d = final.get("diagnostics") or {}
            print("shellmesh_client: job %s: %s tets, %s points, fill %.1f %%" % (
                jid, d.get("tets"), d.get("points"), 100 * float(d.get("fill", 0))),
                file=sys.stderr)
        return EXIT_OK
    except KeyboardInterrupt:
        if jid:
            try:
                cancel(a.server, jid, token=token, timeout=5)
            except ShellmeshError:
                pass
        print("shellmesh_client: %s: interrupted" % a.input, file=sys.stderr)
        return EXIT_CANCELED
    except Unreachable as e:
        print("shellmesh_client: %s" % e, file=sys.stderr)
        return EXIT_INTERNAL
    except ShellmeshError as e:
        detail = (e.problem or {}).get("detail") or str(e)
        print("shellmesh_client: %s: %s" % (a.input, detail), file=sys.stderr)
        return e.exit_code
    except OSError as e:
        print("shellmesh_client: %s" % e, file=sys.stderr)
        return EXIT_OUTPUT


if __name__ == "__main__":
    sys.exit(main())
