# Park around an obstacle: 1-reach with a moving goal and an obstacle on the car with
# inertia, where the car must also be slow inside the goal's disc; initial distribution
# stationary.
#
# A variant of inertia_reach_goal_obs.spec (the geometry and update rule of the paper's
# reach_goal_obs.spec, GenRL appendix Fig. 19b); the paper has no such task.  The car
# starts at rest near the origin and must be, at some step, within 1 of the goal
# (4, 8) + (0.5 i, 0) with both velocity components in (-1, 1) (a tenth of max_speed),
# while always staying out of the obstacle [1, 5] x [3, 5] (fixed), which blocks the
# straight path of the training instances: `achieve park ensuring avoid(obs)`, park =
# goal and slow, where `slow` bounds obs components 2 and 3, (vx, vy).  The car has to
# get around the obstacle and then brake.  One edge in the abstract graph.
#
# `slow` is a predicate of its own because a shift of a predicate that mixes positions
# and thresholds is ambiguous (E408): `update_pred goal shift` moves the goal inside
# `park` and leaves the speed bound alone.
#
# Here: train 0..5, open test range (until five consecutive failures); training edges
# of 30 steps (inertia_park.spec).
#
# Feasibility (inertia_car defaults; accelerating and braking in one straight line, the
# car covers at most 25.4 and ends slow in the 30 steps of a training edge, about 55.4
# in the 60 of a test episode): the path around the obstacle leaves 9.0-10.8 to the
# goal's disc in training; the goal moves along y = 8, never into the obstacle; from
# instance 19 on the straight line from the origin to the goal passes below the
# obstacle, and it stays under 55.4 through instance 102.
#
# Results (planner, genrl-ir and genrl, 3 seeds): docs/results.md, "The car with
# inertia".

env inertia_car

region obs = box((1, 3), (5, 5))

pred goal = reach((4, 8), 1)
pred slow = above(2, -1) and below(2, 1) and above(3, -1) and below(3, 1)
pred park = goal and slow

task inertia_park_obs {
    init normal((0, 0), 0.3)
    spec achieve park ensuring avoid(obs)
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..

learn {
    horizon = 30
}
