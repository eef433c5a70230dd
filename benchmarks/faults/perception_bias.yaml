# Reactive benchmark, case 1: perception is off by 1.5 cm and 0.1 rad, in a random direction per scene.
faults:
  - {service: perception, random_bias: {distance: 0.015, yaw: 0.1}}
