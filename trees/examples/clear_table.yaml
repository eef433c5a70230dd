# Clear the table: pick every object perception sees, nearest first, and place it on the tray;
# stop at the first object that cannot be moved.
# Composed only of registered nodes and the pickup / place subtrees (no new Python); see
# docs/authoring_tasks.md. Run it in the scene made for it:
#   bt-manip run trees/examples/clear_table.yaml --scene clear_table --goal config/goals/clear_table.yaml
tree: clear_table
description: pick every object in turn and place it on the tray
inputs:
  pickup_template: {type: dict, default: {}, description: "pickup-section keys used for every object (lift, ...)"}
  place_template: {type: dict, required: true, description: "place-section keys (a region on the tray, approach, ...)"}
  seed: {type: int, default: 0}
outputs:
  names: {type: list, description: "the objects, in the order they were taken"}
  failed: {type: list, description: objects that could not be picked and placed}
  pickup_result: {type: PickupResult, description: the last PickupResult}
  place_result: {type: PlaceResult, description: the last PlaceResult}
include: [../pickup.yaml, ../place.yaml]
root:
  Sequence:
    name: clear_table
    children:
      - ListObjects: {name: list_objects, objects: $objects, names: $names}
      - MakePlaceGoal: {name: make_place_goal, section: $place_template, goal: $place_goal}
      - ForEach:
          name: each_object
          items: $objects
          item: $object
          index: $current_object
          count: $total_objects
          failed: $failed
          stop_on_failure: true    # a place that fails leaves the object held: stop there
          child:
            Sequence:
              name: move_one_object
              children:
                - MakePickupGoal: {name: make_pickup_goal, object: $object, section: $pickup_template, goal: $pickup_goal}
                - Subtree: {ref: pickup, name: pick_one, ports: {pickup: $pickup_goal, place: $place_goal, seed: $seed,
                                                                pickup_result: $pickup_result,
                                                                object_in_hand: $object_in_hand,
                                                                object_pose: $object_pose}}
                - Subtree: {ref: place, name: place_one, ports: {place: $place_goal, pickup: $pickup_goal,
                                                                grasp: $pickup_result.grasp,
                                                                object_in_hand: $object_in_hand,
                                                                object_pose: $object_pose, seed: $seed,
                                                                place_result: $place_result}}
