import signal
import sys

from .cli import main

signal.signal(signal.SIGINT, signal.default_int_handler)  # see orchestrator/__init__.py
sys.exit(main())
