"""Every parameter of every node, typed once: the table and what reads YAML into it.

``spec`` (one parameter's name, type, default, unit, range and run-time
change policy), ``rows`` and ``controller_rows`` (the rows of the plant,
trajectory and controller), ``rules`` (the checks across parameters),
``table`` (the whole table, ``NODES``, defaults and validation), ``typed``
(the frozen per-node structs generated from the table), ``scenario`` (the
three structs a run is handed) and ``config`` (YAML params files read into a
scenario).

May import :mod:`twomr_control.robot` (the layout the rules check) and
nothing else of the package: the laws and the nodes read the table, never
the other way round.
"""
