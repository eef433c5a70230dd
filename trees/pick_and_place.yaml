# Pick up an object and place it: the pickup and place trees composed as subtrees; the grasp and
# the way the object is held flow from pickup into place through port remapping. The place section
# goes to the pickup too: its OrderGraspsByPlace tries first the grasps that leave a feasible place.
tree: pick_and_place
description: pick up the pickup goal's object and place it where the place goal says
inputs:
  pickup: {type: PickupGoal, required: true, description: the pickup goal}
  place: {type: PlaceGoalSpec, required: true, description: the place section of the goal}
  seed: {type: int, default: 0, description: motion planner seed}
outputs:
  pickup_result: {type: PickupResult}
  place_result: {type: PlaceResult}
include: [pickup.yaml, place.yaml]
root:
  Sequence:
    name: pick_and_place
    children:
      - Subtree: {ref: pickup, name: pickup, ports: {pickup: $pickup, place: $place, seed: $seed,
                                                    pickup_result: $pickup_result,
                                                    object_in_hand: $object_in_hand, object_pose: $object_pose}}
      - Subtree: {ref: place, name: place, ports: {place: $place, pickup: $pickup, grasp: $pickup_result.grasp,
                                                  object_in_hand: $object_in_hand, object_pose: $object_pose,
                                                  seed: $seed, place_result: $place_result}}
