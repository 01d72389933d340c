# Choice on the car with inertia: visit g1 or g2, then the goal, always avoiding the
# wall; the start moves.
#
# Ports: examples/choice.spec (GenRL paper, Fig. 2, Table 2 (first row) and appendix
# Table 6 (first row)) from car2d to inertia_car: the same geometry and update rule, but
# the action is an acceleration, so the car reaches g1 or g2 moving and has to turn
# towards the goal with the speed it brings.
#
# A wall [1.5, 7.5] x [5, 7] stands between the start (near (i, 0) in instance i, at
# rest) and the goal (4.5, 12).  The car passes it on the left, through g1 (the disc of
# radius 1 around (0, 6)), or on the right, through g2 (around (9, 6)).  The start moves
# 1 to the right per instance; the geometry is symmetric about x = 4.5, so g1 is the
# closer way for instances 0..4 and g2 from instance 5 on: the policy generator must
# learn the guard (i <= 4) at the branching vertex.
#
# `(achieve g1 or achieve g2); achieve goal ensuring avoid(wall)` reads
# ((achieve g1 or achieve g2); achieve goal) ensuring avoid(wall): the abstract graph is
# the paper's diamond 0 -> 1 (g1), 0 -> 2 (g2), 1 -> 3, 2 -> 3 (goal), every edge
# avoiding the wall.
#
# Paper's numbers (car2d original; GenRL, |T| = 6): all training instances, 7 unseen,
# learned guard (i <= 4) (Table 2); appendix Table 6: best 7 unseen (600-1000
# iterations), guard (i <= 5).  The paper has no car with inertia.
# Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (inertia_car defaults; full acceleration from rest covers at most 12.8 in
# the 15 steps of a training edge and 57.8 in the 60 of a test episode): along the
# shorter branch the legs leave 5.4-6.6 and 7.5 to the next disc in instances 0..13
# (whole path 12.9-14.1); in training the longer branch is 0.6-4.9 longer.  The start
# passes under the wall (y = 0 against y >= 5); the path through g2 stays under 57.8
# through instance 60 (counted along straight legs: turning at g2 with speed costs
# more).
#
# Results (planner, genrl-ir and genrl, 3 seeds): docs/results.md, "The car with
# inertia".

env inertia_car

region wall = box((1.5, 5), (7.5, 7))

pred g1 = reach((0, 6), 1)
pred g2 = reach((9, 6), 1)
pred goal = reach((4.5, 12), 1)

task inertia_choice {
    init normal((0, 0), 0.3)
    spec (achieve g1 or achieve g2); achieve goal ensuring avoid(wall)
    update_init shift (1, 0)
}

train 0..5
test 6..
