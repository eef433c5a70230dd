# Reactive benchmark, case 3: the place surface is 1 cm higher than the planning scene believes.
faults:
  - {node: move_to_preplace, world: raise_support, height: 0.01}
