# 1-reach with a moving initial distribution and a moving goal.
#
# Reproduces: GenRL paper, Fig. 4 ("Moving initial and goal distributions"), appendix
# Fig. 20a, Table 1 (first row) and appendix Table 3 (third row).
#
# The car starts near the origin and must come within 1 of (4, 8); the start and the
# goal both move 0.5 to the right per instance, so every instance is the base task
# translated: eta_{i+1}(s) = eta_i(s - (0.5, 0)), reach(g) -> reach(g + (0.5, 0)).
#
# Paper's numbers (GenRL):
#   appendix Table 3, |T| = 6: best 13 unseen (after 200 and 400 iterations);
#   Table 1, |T| = 5: all training, 4 unseen (PSMP All / 8, Base2 All / 2, Base3 All / 1).
# This file uses the appendix's |T| = 6 (train 0..5) and the open test protocol; for
# Table 1's setting write `train 0..4` and `test 5..`.
#
# Feasibility: the geometry is the same in every instance (8.4 to the goal's disc,
# 15 steps per training edge, 60 per test episode): every instance is reachable.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 200 (200, 200, 200, 200,
# 200); genrl-ir before the goal frame and the waypoint detours (1a18cb4), All / 200;
# genrl, the paper's algorithm at its default settings (run at 95d1505), All / 0; genrl
# with kappa_template = io_biases and kappa_noise = 0.2 All / 22 (25, 32, 7, 22, 7).

env car2d

pred goal = reach((4, 8), 1)

task reach_both {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (0.5, 0)
    update_init shift (0.5, 0)
}

train 0..5
test 6..
