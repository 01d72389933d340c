# Choice with a moving goal: the goal stays vertically above the start.
#
# Reproduces: GenRL paper, Fig. 7 ("Choice with moving goal"), Fig. 28 (its
# trajectories), Table 2 (second row) and appendix Table 6 (second row).
#
# As choice.spec: a wall [1.5, 7.5] x [5, 7], passed on the left through g1 (around
# (0, 6)) or on the right through g2 (around (9, 6)), radius 1.  The start (near
# (i, 0)) and the goal (around (i, 12)) both move 1 to the right per instance, so the
# goal is always straight above the start and the wall blocks the straight way for
# instances 2..7.  The two branches cost the same at x = 4.5: g1 is the closer way for
# instances 0..4, g2 from 5 on (guard (i <= 4)).  Abstract graph: the diamond
# 0 -> {1 (g1), 2 (g2)} -> 3 (goal).
#
# Paper's numbers (GenRL, |T| = 6): all training instances, 5 unseen, guard (i <= 4)
# (Table 2); appendix Table 6: FAIL after 200 iterations, 5 unseen from 400 on, guard
# (i <= 5).  Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (speed <= 1, 15 steps per training edge, 60 per test episode): along the
# shorter branch the legs leave 5.4-7.2 to the next disc in instances 0..13; the legs
# grow by about 1 per instance after that, the whole path staying under 54 (0.9 x 60
# steps) through instance 35.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 33 (33, 33, 34, 33, 33;
# with ir_stop = off, 33 on every seed); genrl-ir before the goal frame and the waypoint
# detours (1a18cb4), All / 3; genrl, the paper's algorithm at its default settings (run
# at 95d1505), All / 0; genrl with kappa_template = io_biases and kappa_noise = 0.2 All
# / 2 (2, 3, 1, 1:0, 2).

env car2d

region wall = box((1.5, 5), (7.5, 7))

pred g1 = reach((0, 6), 1)
pred g2 = reach((9, 6), 1)
pred goal = reach((0, 12), 1)

task choice_goal {
    init normal((0, 0), 0.3)
    spec (achieve g1 or achieve g2); achieve goal ensuring avoid(wall)
    update_pred goal shift (1, 0)
    update_init shift (1, 0)
}

train 0..5
test 6..
