"""Runs `optima` commands as real processes without paying the imports each time.

It imports the command line and the libraries its commands load (torch, numba, zenoh, ...) once, then for
each request on stdin (a JSON line: argv, cwd, env, stdout and stderr paths) forks a child. The child is a
fresh process that runs `optima.cli.main(argv)` as `python -m optima.cli` would, with its own stdout and
stderr files, and exits with main's code; an exception that escapes main prints its traceback, as Python
does. This process answers the child's pid at once and its exit code when it ends (JSON lines on stdout).
Benchmarks pin threads before their libraries load, so they must not run through here."""

import atexit
import json
import os
import sys
import traceback

import numpy  # noqa: F401  (imported for the children: what the commands load)
import torch  # noqa: F401
import zenoh  # noqa: F401

import optima.app.evaluate  # noqa: F401
import optima.app.launcher  # noqa: F401
import optima.app.train  # noqa: F401
import optima.experiments.runner  # noqa: F401
from optima.cli import main


def child(request: dict) -> None:
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    for fd, path in ((1, request["stdout"]), (2, request["stderr"])):
        os.dup2(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), fd)
    os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
    sys.argv = [sys.argv[0], *request["argv"]]
    try:
        code = main(request["argv"])
    except SystemExit as exc:  # what `python -m` does with it: a code, or a message and 1
        code = exc.code
        if code is not None and not isinstance(code, int):
            print(code, file=sys.stderr)
            code = 1
    except BaseException:
        traceback.print_exc()
        code = 1
    # what interpreter exit does that a command can observe (atexit handlers, flushed output), without the
    # second or so of tearing down torch's and numba's modules
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)


def serve() -> None:
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        request = json.loads(line)
        sys.stdout.flush()
        pid = os.fork()
        if pid == 0:
            child(request)
        print(json.dumps({"pid": pid}), flush=True)
        _, status = os.waitpid(pid, 0)
        print(json.dumps({"returncode": os.waitstatus_to_exitcode(status)}), flush=True)


if __name__ == "__main__":
    serve()
