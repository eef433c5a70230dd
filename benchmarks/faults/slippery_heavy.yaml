# Reactive benchmark, case 2: the target is slippery and heavy (friction 0.3, 0.8 kg), unknown to the robot.
faults:
  - {node: move_to_pregrasp, world: target_dynamics, friction: 0.3, mass: 0.8}
