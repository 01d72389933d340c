# 1-reach with a moving goal and an obstacle on the car with inertia, initial
# distribution stationary.
#
# Ports: examples/reach_goal_obs.spec (GenRL paper, appendix Fig. 19b and appendix
# Table 3, fifth row) from car2d to inertia_car: the same geometry and update rule, but
# the action is an acceleration, so the car cannot turn on the spot and must brake or
# swing wide to get around the obstacle.
#
# The car starts at rest near the origin and must come within 1 of the goal
# (4, 8) + (0.5 i, 0) while always staying out of the obstacle [1, 5] x [3, 5] (fixed),
# which blocks the straight path of the training instances.  One edge in the abstract
# graph.
#
# Paper's numbers (car2d original; GenRL, appendix Table 3, |T| = 6): all training
# instances, best 15 unseen (after 200 iterations).  The paper has no car with inertia.
# Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (inertia_car defaults; full acceleration from rest covers at most 12.8 in
# the 15 steps of a training edge and 57.8 in the 60 of a test episode): the path
# around the obstacle leaves 9.0-10.8 to the goal's disc in training; the goal moves
# along y = 8, never into the obstacle; from instance 19 on the straight line from the
# origin to the goal passes below the obstacle, and it stays under 57.8 through
# instance 107.
#
# Results (planner, genrl-ir and genrl, 3 seeds): docs/results.md, "The car with
# inertia".

env inertia_car

region obs = box((1, 3), (5, 5))

pred goal = reach((4, 8), 1)

task inertia_reach_goal_obs {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(obs)
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..
