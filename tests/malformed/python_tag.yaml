# problem: a python tag would run code under an unsafe loader; safe_load rejects it as invalid YAML
# path: -
# expect: invalid YAML
# expect: python/object/apply:os.system
name: python_tag
sim: !!python/object/apply:os.system ["echo pwned > blockrun_python_tag_ran.txt"]
blocks:
  g: {type: gain}
