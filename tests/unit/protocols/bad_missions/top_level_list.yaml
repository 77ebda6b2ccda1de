# expect: the top level must be a mapping of mission fields, not a list
- swarm: test
