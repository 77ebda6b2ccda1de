"""Flight execution shared by every agent and the supervisor.

The schedule, obstacle plans, switching, holds and re-plans.
"""
