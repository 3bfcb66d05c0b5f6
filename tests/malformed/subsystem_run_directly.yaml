# problem: a subsystem file (it declares inputs: and outputs:) given as the diagram to run
# path: inputs
# expect: this is a subsystem
# expect: use it from a diagram
# absent: is not connected
name: subsystem_run_directly
blocks:
  g: {type: gain, params: {k: 2.0}}
inputs: {u: g.u}
outputs: {y: g.y}
