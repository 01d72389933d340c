# 1-reach with a moving goal on the car with inertia, initial distribution stationary.
#
# Ports: examples/reach_goal.spec (GenRL paper, appendix Fig. 19a and appendix Table 3,
# second row) from car2d to inertia_car: the same geometry and update rule, but the
# action is an acceleration, so the car keeps moving after the action stops and must
# brake to stay anywhere.
#
# The car starts at rest near the origin and must come within 1 of the goal, which
# starts at (4, 8) and moves 0.5 to the right per instance:
# update_pred(reach(g)) = reach(g + (0.5, 0)).  One edge in the abstract graph.
# Passing through the goal's disc is enough (`achieve`); inertia_park.spec must stop in
# it.
#
# Paper's numbers (car2d original; GenRL, appendix Table 3, |T| = 6): all training
# instances, best 21 unseen (after 200 iterations; 10 after 1000).  The paper has no
# car with inertia.
# Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (inertia_car defaults: dt 0.1, max_accel 20, drag 0.5, max_speed 10;
# full acceleration from rest covers at most 2.8 in 5 steps, 12.8 in the 15 steps of a
# training edge and 57.8 in the 60 of a test episode): the distance left to the goal's
# disc is 8.4-9.7 in training and stays under 57.8 through instance 107 (goal at
# (57.5, 8)).
#
# Results (planner, genrl-ir and genrl, 3 seeds): docs/results.md, "The car with
# inertia".

env inertia_car

pred goal = reach((4, 8), 1)

task inertia_reach_goal {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..
