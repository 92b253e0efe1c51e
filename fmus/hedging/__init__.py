"""The hedging FMU's pythonfmu script (hedging.py); packaged so that the build step finds it."""
