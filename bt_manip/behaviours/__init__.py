"""bt_manip's domain nodes (py_trees leaves and decorators).

Thin by design: each reads its ports, calls the services (``self.services``), writes its
ports. Every module here is imported by the node registry's discovery, which registers its
node types.
"""
