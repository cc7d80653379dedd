import logging
import os
import sys

from physpose.cli.main import main

code = main()
if sys.argv[1:2] in (["container"], ["run"]):
    # A node process leaves without the interpreter's finalization once its nodes are down and its bus closed:
    # a native thread (Zenoh's, through PyO3) that calls back into Python while daemon threads are being torn
    # down is killed by a forced unwind, which aborts the process ("FATAL: exception not rethrown", SIGABRT),
    # seen once in CI at a serial bridge's stop.
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code if isinstance(code, int) else 1)
raise SystemExit(code)
