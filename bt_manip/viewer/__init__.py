"""The browser viewer (``bt-manip view``, ``run --view``, ``step --view``): the tree as a graph with
each node's status, feedback and the blackboard per tick, the 3D scene, and a timeline.

:mod:`.record` adds the world's state to the tick log, :mod:`.model` turns a log into what the
page draws, :mod:`.server` serves the page (``static/``, three.js vendored: nothing is loaded from
the internet) on the loopback address by default.
"""
