"""swarm-gcs ground side: vehicle links, control laws, planner, agents, mission supervisor and CLI."""
