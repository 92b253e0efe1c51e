"""`python -m orchestrator.hosts HOST SYSTEM.ssp ...`: orchestrator.hosts.run's command."""
import sys

from .run import main

sys.exit(main())
