# The object_manipulator's place action as a behaviour tree (the object is already held).
# Resolve the place locations (written poses, xy + yaw on the support, or a region), test each one
# (PlaceLocationResult codes, in the original's order), then try the feasible ones in order:
# move to the preplace, descend, release, detach, retreat.
tree: place
description: place the held object (PlaceGoal -> PlaceResult)
inputs:
  place: {type: PlaceGoalSpec, required: true, description: the place section of the goal (locations or a region)}
  pickup: {type: PickupGoal, required: true, description: the pickup goal that picked the object}
  grasp: {type: any, default: null, description: the grasp holding the object}
  object_in_hand: {type: pose, required: true, description: the object's pose in the hand frame}
  object_pose: {type: pose, required: true, description: where the object rested before pickup}
  seed: {type: int, default: 0, description: motion planner seed}
outputs:
  place_result: {type: PlaceResult, description: the PlaceResult}
  current_location: {type: int, description: index (1-based) of the location being tried}
  total_locations: {type: int, description: number of feasible locations}
subtrees:
  execute_place:
    description: execute one feasible place location; failures report their PlaceLocationResult code
    inputs:
      goal: {type: PlaceGoal, required: true}
      plan: {type: PlacePlan, required: true, description: a PlacePlan from TestPlaceLocations}
      seed: {type: int, default: 0}
    root:
      Sequence:
        name: execute_place
        children:
          - MoveArmTo: {name: move_to_preplace, joints: $plan.preplace_q, goal: $goal, stage: move, seed: $seed,
                        failure_code: MOVE_ARM_FAILED, continuation: true}
          # the object may have fallen out of the hand on the way: releasing an empty hand is no place
          - Selector:
              name: check_still_held
              children:
                - CheckGrasp: {name: still_holding_at_preplace}
                - Sequence:
                    name: dropped_on_the_way
                    children:
                      - DetachObject: {name: forget_dropped_object, goal: $goal, forget: true}
                      - Fail: {name: object_dropped_on_the_way, code: PLACE_FAILED,
                               message: the object fell out of the hand on the way to the place}
          # use_reactive_place: descend past the place pose until the hand's sensors feel the surface
          - Selector:
              name: descend_open_loop_or_reactive
              memory: true
              children:
                - Sequence:
                    name: open_loop_descend
                    children:
                      - CheckBlackboard: {name: open_loop_descend_asked, key: $goal.use_reactive_place, value: false}
                      - InterpolatedMove: {name: descend, translation: $goal.approach, distance: $plan.approach_distance,
                                           goal: $goal, stage: place, failure_code: PLACE_FAILED}
                - Sequence:
                    name: reactive_descend_branch
                    children:
                      - CheckBlackboard: {name: reactive_descend_asked, key: $goal.use_reactive_place, value: true}
                      - ReactiveDescend: {name: reactive_descend_guarded, goal: $goal, distance: $plan.approach_distance,
                                          failure_code: PLACE_FAILED}
          - SetHandPosture: {name: release, posture: RELEASE}
          - DetachObject: {name: detach, goal: $goal}
          # the hand may start touching a neighbour by 2 mm (tracking after the descent), moving away
          - InterpolatedMove: {name: retreat, along: retreat, distance: $goal.desired_retreat_distance,
                               min_distance: $goal.min_retreat_distance, goal: $goal, stage: retreat,
                               anchor_contact: 0.002, failure_code: RETREAT_FAILED}
root:
  Sequence:
    name: place
    children:
      - FailureIsSuccess:
          name: place_main
          child:
            Sequence:
              name: plan_and_try
              children:
                - PlanPlaceLocations: {place: $place, pickup: $pickup, grasp: $grasp, object_pose: $object_pose,
                                       goal: $goal, locations: $locations}
                - RequireHandSensors: {name: reactive_needs_sensors, when: $goal.use_reactive_place,
                                       option: use_reactive_place, error: $error}
                - TestPlaceLocations: {goal: $goal, object_in_hand: $object_in_hand, plans: $plans, tested: $tested}
                - Selector:
                    name: execute_unless_testing
                    children:
                      - CheckBlackboard: {name: feasibility_only, key: $goal.only_perform_feasibility_test, value: true}
                      - TryEach:
                          name: try_locations
                          items: $plans
                          item: $plan
                          index: $current_location
                          count: $total_locations
                          continue_if: $continuation
                          child:
                            Attempt:
                              name: place_attempt
                              item: $plan
                              kind: place
                              attempts: $attempts
                              continuation: $continuation
                              child:
                                Subtree: {ref: execute_place, ports: {goal: $goal, plan: $plan, seed: $seed}}
      - MakePlaceResult: {goal: $goal, tested: $tested, attempts: $attempts, error: $error, result: $place_result}
