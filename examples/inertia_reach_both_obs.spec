# 1-reach with a moving initial distribution, a moving goal and a fixed obstacle, on
# the car with inertia.
#
# Ports: examples/reach_both_obs.spec (GenRL paper, appendix Fig. 20b and appendix
# Table 3, last row) from car2d to inertia_car: the same geometry and update rules, but
# the action is an acceleration (the car starts at rest and must brake or swing wide to
# get around the obstacle).
#
# The car starts at rest near the origin and must come within 1 of (4, 8) while always
# staying out of the obstacle [1, 5] x [3, 5].  Start and goal move 0.5 to the right per
# instance; the obstacle does not, so the detour it forces shrinks as i grows and
# vanishes from instance 7 on.  One edge in the abstract graph.
#
# Paper's numbers (car2d original; GenRL, appendix Table 3, |T| = 6): all training
# instances, 8 unseen after every iteration count (200 to 1000).  The paper has no car
# with inertia.
# Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (inertia_car defaults; full acceleration from rest covers at most 12.8 in
# the 15 steps of a training edge): 8.4-9.8 left to the goal's disc in every instance;
# start and goal never touch the obstacle.
#
# Results (planner, genrl-ir and genrl, 3 seeds): docs/results.md, "The car with
# inertia".

env inertia_car

region obs = box((1, 3), (5, 5))

pred goal = reach((4, 8), 1)

task inertia_reach_both_obs {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(obs)
    update_pred goal shift (0.5, 0)
    update_init shift (0.5, 0)
}

train 0..5
test 6..
