# Park: 1-reach with a moving goal on the car with inertia, where the car must also be
# slow inside the goal's disc; initial distribution stationary.
#
# A variant of inertia_reach_goal.spec (the geometry and update rule of the paper's
# reach_goal.spec, GenRL appendix Fig. 19a); the paper has no such task.  The car
# starts at rest near the origin and must be, at some step, within 1 of the goal
# (4, 8) + (0.5 i, 0) with both velocity components in (-1, 1) (a tenth of max_speed,
# 0.1 per step): `achieve park`, park = goal and slow, where `slow` bounds obs
# components 2 and 3, (vx, vy).  Driving through the disc at speed is not enough: the car has to brake,
# which needs a policy that reads its velocity.  One edge in the abstract graph.
#
# `slow` is a predicate of its own because a shift of a predicate that mixes positions
# and thresholds is ambiguous (E408): `update_pred goal shift` moves the goal inside
# `park` and leaves the speed bound alone.
#
# Here: train 0..5, open test range (until five consecutive failures); training edges
# of 30 steps (the default 15 barely suffice to stop in the disc of instance 5).
#
# Feasibility (inertia_car defaults: dt 0.1, max_accel 20, drag 0.5, max_speed 10):
# accelerating and braking in one straight line, the car covers at most 10.4 and ends
# slow in 15 steps, 25.4 in the 30 of a training edge and about 55.4 in the 60 of a test
# episode; braking from full speed takes 5 steps and 1.6.  The distance to the goal's
# disc is 8.4-9.7 in training and stays under 55.4 through instance 102.
#
# Results (planner, genrl-ir and genrl, 3 seeds): docs/results.md, "The car with
# inertia".

env inertia_car

pred goal = reach((4, 8), 1)
pred slow = above(2, -1) and below(2, 1) and above(3, -1) and below(3, 1)
pred park = goal and slow

task inertia_park {
    init normal((0, 0), 0.3)
    spec achieve park
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..

learn {
    horizon = 30
}
