# problem: --blocks names a module that cannot be imported (the file itself is valid)
# args: --blocks no_such_blockrun_plugin_module
# path: -
# file: <command line>
# expect: cannot import block module
# expect: no_such_blockrun_plugin_module
name: blocks_module_missing
sim: {t_end: 0.1, dt: 0.01}
blocks:
  src: {type: step}
  g: {type: gain}
  i: {type: integrator}
connections:
  - {from: src.y, to: g.u}
  - {from: g.y, to: i.u}
