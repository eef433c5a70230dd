# The reactive grasp (pr2_gripper_reactive_approach's behaviour) over the hand's sensors: a library of
# subtrees that pickup.yaml runs when the goal asks for use_reactive_execution. The numbers are the
# robot config's hand.reactive section.
tree: reactive
description: reactive grasp subtrees (guarded approach with side-steps, compliant close, grasp adjustment)
subtrees:
  grasp:
    description: approach, close and check one grasp reactively; failures report their GraspResult code
    inputs:
      goal: {type: PickupGoal, required: true}
      plan: {type: any, required: true, description: a GraspPlan from TestGrasps}
    root:
      Sequence:
        name: reactive_grasp
        children:
          - ReactiveApproach: {name: reactive_approach, goal: $goal, plan: $plan, failure_code: MOVE_ARM_FAILED}
          - CompliantClose: {name: compliant_close, goal: $goal}
          - AdjustGrasp: {name: adjust_grasp, goal: $goal}
          - Selector:
              name: check_grasp
              children:
                - ReactiveCheckGrasp: {name: hand_occupied}
                - Sequence:
                    name: empty_hand
                    children:
                      - SetHandPosture: {name: release, posture: RELEASE}
                      - InterpolatedMove: {name: retreat_empty, along: retreat, distance: $plan.grasp.min_approach_distance,
                                           min_distance: 0.0, goal: $goal, stage: retreat, anchor_contact: 0.005,
                                           failure_code: GRASP_FAILED}
                      - Fail: {name: grasp_failed, code: GRASP_FAILED, message: the hand closed on nothing}
