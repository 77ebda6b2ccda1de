"""``python -m gcs.cli``: the ``swarm-gcs`` command (agent and SITL subprocesses use it)."""

from gcs.cli.main import main

raise SystemExit(main())
