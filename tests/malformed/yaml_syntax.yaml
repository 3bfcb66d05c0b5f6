# problem: a flow mapping is never closed (YAML syntax error); the message gives the line and says it is invalid YAML
# path: -
# expect: invalid YAML
# expect: fix the YAML syntax
name: yaml_syntax
blocks:
  g: {type: gain, params: {k: 2.0}
  i: {type: integrator}
connections: []
