# The object_manipulator's pickup action as a behaviour tree.
# Plan grasp candidates, test every one for feasibility (cheapest checks first, each failure with
# its GraspResult code; when none of a recognised object's database grasps is feasible, the cluster
# planner's are tested too), then try the feasible ones in order until one is held and lifted.
tree: pickup
description: pick up the goal's target object (PickupGoal -> PickupResult)
inputs:
  pickup: {type: PickupGoal, required: true, description: the pickup goal}
  seed: {type: int, default: 0, description: motion planner seed}
  place: {type: PlaceGoalSpec, default: null, description: the place this pickup is for (pick and place) -- feasible grasps
                                                 whose held object has a feasible place go first}
outputs:
  pickup_result: {type: PickupResult, description: the PickupResult}
  object_in_hand: {type: pose, description: how the object is held (its pose in the hand frame)}
  object_pose: {type: pose, description: where the object rested before it was lifted}
  current_grasp: {type: int, description: index (1-based) of the grasp being tried}
  total_grasps: {type: int, description: number of feasible grasps}
subtrees:
  execute_grasp:
    description: execute one feasible grasp; failures report their GraspResult code
    inputs:
      goal: {type: PickupGoal, required: true}
      plan: {type: GraspPlan, required: true, description: a GraspPlan from TestGrasps}
      seed: {type: int, default: 0}
    outputs:
      object_in_hand: {type: pose}
      object_pose: {type: pose}
    root:
      Sequence:
        name: execute_grasp
        children:
          - MoveArmTo: {name: move_to_pregrasp, joints: $plan.pregrasp_q, goal: $goal, stage: move, seed: $seed,
                        failure_code: MOVE_ARM_FAILED, continuation: true}
          - SetHandPosture: {name: open_hand, posture: PRE_GRASP}
          # use_reactive_execution: the reactive grasp (reactive_grasp below) instead of approach, close, check
          - Selector:
              name: grasp
              memory: true
              children:
                - Sequence:
                    name: open_loop_grasp
                    children:
                      - CheckBlackboard: {name: open_loop_grasp_asked, key: $goal.use_reactive_execution, value: false}
                      - InterpolatedMove: {name: approach, along: approach, distance: $plan.approach_distance,
                                           min_distance: $plan.grasp.min_approach_distance, goal: $goal, stage: grasp,
                                           failure_code: MOVE_ARM_FAILED}
                      - SetHandPosture: {name: close_hand, posture: GRASP, max_effort: $goal.max_contact_force}
                      - Selector:
                          name: check_grasp
                          children:
                            - CheckGrasp: {name: hand_occupied}
                            - Sequence:
                                name: empty_hand
                                children:
                                  - SetHandPosture: {name: release, posture: RELEASE}
                                  - InterpolatedMove: {name: retreat_empty, along: retreat, distance: $plan.grasp.min_approach_distance,
                                                       min_distance: 0.0, goal: $goal, stage: retreat, failure_code: GRASP_FAILED}
                                  - Fail: {name: grasp_failed, code: GRASP_FAILED, message: the hand closed on nothing}
                - Sequence:
                    name: reactive_grasp
                    children:
                      - CheckBlackboard: {name: reactive_grasp_asked, key: $goal.use_reactive_execution, value: true}
                      - Subtree: {ref: reactive_grasp, ports: {goal: $goal, plan: $plan}}
          - AttachObject: {name: attach, goal: $goal, object_in_hand: $object_in_hand, object_pose: $object_pose}
          # use_reactive_execution: how the object is held, re-estimated from the pads and the opening (the
          # fingers square a box that perception saw turned); the planning scene's attached object follows
          - Selector:
              name: held_pose_believed_or_sensed
              children:
                - CheckBlackboard: {name: held_pose_as_believed, key: $goal.use_reactive_execution, value: false}
                - EstimateHeldPose: {name: estimate_held_pose, goal: $goal, object_in_hand: $object_in_hand,
                                     estimate: $object_in_hand, correction: $held_correction}
          # use_reactive_lift: lift servoing the grip force on slip
          - Selector:
              name: lift_open_loop_or_reactive
              memory: true
              children:
                - Sequence:
                    name: open_loop_lift
                    children:
                      - CheckBlackboard: {name: open_loop_lift_asked, key: $goal.use_reactive_lift, value: false}
                      - InterpolatedMove: {name: lift, translation: $goal.lift, goal: $goal, stage: lift,
                                           held_start_contacts: true, failure_code: LIFT_FAILED}
                - Sequence:
                    name: reactive_lift_branch
                    children:
                      - CheckBlackboard: {name: reactive_lift_asked, key: $goal.use_reactive_lift, value: true}
                      - ReactiveLift: {name: reactive_lift_servo, goal: $goal, failure_code: LIFT_FAILED}
          # the object may have slipped out during the lift: the hand must still hold it (the original's
          # LIFT_FAILED); the planning scene then no longer holds it attached, nor knows where it went
          - Selector:
              name: check_held
              children:
                - CheckGrasp: {name: still_holding}
                - Sequence:
                    name: dropped
                    children:
                      - DetachObject: {name: forget_object, goal: $goal, forget: true}
                      - Fail: {name: object_dropped, code: LIFT_FAILED, message: the object slipped out of the hand during the lift}
  # The reactive grasp (pr2_gripper_reactive_approach's behaviour) over the hand's sensors; the numbers
  # are the robot config's hand.reactive section.
  reactive_grasp:
    description: approach, close and check one grasp reactively; failures report their GraspResult code
    inputs:
      goal: {type: PickupGoal, required: true}
      plan: {type: GraspPlan, required: true, description: a GraspPlan from TestGrasps}
    root:
      Sequence:
        name: reactive_grasp_steps
        children:
          - ReactiveApproach: {name: reactive_approach, goal: $goal, plan: $plan, failure_code: MOVE_ARM_FAILED}
          - CompliantClose: {name: compliant_close, goal: $goal}
          - AdjustGrasp: {name: adjust_grasp, goal: $goal}
          # with memory: the check takes ticks (a sample after the close); without, the selector would
          # re-start it every tick and cut the empty-hand release short, over and over
          - Selector:
              name: reactive_check_grasp
              memory: true
              children:
                - ReactiveCheckGrasp: {name: hand_occupied_reactive}
                - Sequence:
                    name: empty_hand_reactive
                    children:
                      - SetHandPosture: {name: release_empty, posture: RELEASE}
                      - InterpolatedMove: {name: retreat_empty_reactive, along: retreat, distance: $plan.grasp.min_approach_distance,
                                           min_distance: 0.0, goal: $goal, stage: retreat, anchor_contact: 0.005,
                                           failure_code: GRASP_FAILED}
                      - Fail: {name: grasp_failed_reactive, code: GRASP_FAILED, message: the hand closed on nothing}
root:
  Sequence:
    name: pickup
    children:
      - FailureIsSuccess:
          name: pickup_main
          child:
            Sequence:
              name: plan_and_try
              children:
                - PlanGrasps: {goal: $pickup, grasps: $grasps, source: $grasp_source, error: $error}
                - TestGrasps: {goal: $pickup, grasps: $grasps, plans: $plans, tested: $tested, feasible: $feasible}
                # No database grasp feasible (a neighbour in the way of every one): a second pass with
                # the cluster planner's candidates on the object's point cluster, tested the same way.
                - If:
                    name: cluster_fallback
                    children:
                      - Sequence:
                          name: none_feasible_from_database
                          children:
                            - CheckBlackboard: {name: none_feasible, key: $feasible, value: 0}
                            - CheckBlackboard: {name: from_database, key: $grasp_source, value: database}
                      - Sequence:
                          name: cluster_pass
                          children:
                            - PlanGrasps: {name: plan_cluster_grasps, goal: $pickup, planner: cluster,
                                           grasps: $grasps, source: $grasp_source, error: $error}
                            - TestGrasps: {name: test_cluster_grasps, goal: $pickup, grasps: $grasps, append: true,
                                           plans: $plans, tested: $tested, feasible: $feasible}
                # With a place section (pick and place): the grasps whose held object can be placed first.
                - OrderGraspsByPlace: {name: order_by_place, goal: $pickup, place: $place, plans: $plans,
                                       ordered: $plans}
                - Selector:
                    name: execute_unless_testing
                    children:
                      - CheckBlackboard: {name: feasibility_only, key: $pickup.only_perform_feasibility_test, value: true}
                      - TryEach:
                          name: try_grasps
                          items: $plans
                          item: $plan
                          index: $current_grasp
                          count: $total_grasps
                          continue_if: $continuation
                          child:
                            Attempt:
                              name: grasp_attempt
                              item: $plan
                              kind: grasp
                              attempts: $attempts
                              continuation: $continuation
                              child:
                                Subtree: {ref: execute_grasp, ports: {goal: $pickup, plan: $plan, seed: $seed,
                                                                      object_in_hand: $object_in_hand,
                                                                      object_pose: $object_pose}}
      - MakePickupResult: {goal: $pickup, tested: $tested, attempts: $attempts, error: $error, result: $pickup_result}
