import signal
import sys

from .cli import main
from .interrupt import SIGNALS, raise_interrupted

signal.signal(signal.SIGINT, signal.default_int_handler)  # see orchestrator/__init__.py
for signum in SIGNALS:  # SIGTERM, SIGHUP: handled like Ctrl-C (orchestrator/interrupt.py)
    if signum != signal.SIGINT:
        signal.signal(signum, raise_interrupted)
sys.exit(main())
