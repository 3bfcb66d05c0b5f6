# yaml-language-server: $schema=../schema/study.schema.json
# A study of a diagram that is no quarter car: the PID loop of examples/pid_tf.yaml with three
# proportional gains, measured by the framework's generic measures (runner/measures.py) on the
# plant output against the step reference. The diagram has no noise: one seed is enough.
#
#   blockrun study diagrams/studies/pid_tf_study.yaml
name: pid_tf_study
description: PID on a second-order plant, proportional gain 2, 8 and 20 (step response)
diagram: ../examples/pid_tf.yaml
seeds: {test: [1, 1]}                 # deterministic diagram: one seed
t_end: 10.0
variants:
  kp: {kp.k: [2.0, 8.0, 20.0]}        # kp_2, kp_8 (the diagram's), kp_20
reference: kp_8
signals: {signal: plant.y, reference: ref.y}   # the roles the generic measures read
measures: [rms_error, overshoot, settling_time, iae, peak]
objective: {all.iae: 1.0, all.overshoot: 1.0}  # no passive run: the values themselves
