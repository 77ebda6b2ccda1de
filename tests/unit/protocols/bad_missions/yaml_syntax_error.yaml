# expect: .yaml:5: not valid YAML
swarm: test
vehicles:
  - {system_id: 1, name: L
