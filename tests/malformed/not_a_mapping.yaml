# problem: the document is a list, not a mapping
# path: -
# expect: must be a mapping
- name: not_a_mapping
- blocks: {}
