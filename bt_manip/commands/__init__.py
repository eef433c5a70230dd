"""Sub-commands of ``bt-manip``; each module defines ``register(subparsers)``."""
