"""The study's definition: what a protocol file says, checked, and the runs it expands to.

``schema`` (typed models), ``source`` (the YAML dialect, line map and one-line errors),
``loader`` (file -> validated protocol), ``checks`` (env registered, algorithms and
hyperparameters known, pretrain sources valid), ``algorithm_names`` (names in a protocol ->
classes and objects), ``plan`` (expansion into runs with stable ids and thresholds).
Nothing here runs training or touches a run directory.
"""
