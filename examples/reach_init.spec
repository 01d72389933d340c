# 1-reach with a moving initial distribution, goal stationary.
#
# Reproduces: GenRL paper, Fig. 5 ("Moving initial distribution, goal stationary"),
# appendix Fig. 18a, Table 1 (second row) and appendix Table 3 (first row).
#
# The car starts near the origin and must come within 1 of the point (4, 8).  Each
# instance starts 0.5 further right: eta_{i+1}(s) = eta_i(s - (0.5, 0)); the goal is
# the same in every instance.  One edge in the abstract graph (0 -> 1).
#
# Paper's numbers (successful instances, GenRL):
#   appendix Table 3, |T| = 6: best 116 unseen (after 200 iterations; 109 after 1000);
#   Table 1, |T| = 10: all 10 training, 10 unseen (PSMP 1 / 3, Base2 8 / 3, Base3 8 / 1).
# This file uses the appendix's |T| = 6 (train 0..5) and the paper's open test
# protocol (unseen instances in increasing order until five consecutive failures).
# For Table 1's setting write `train 0..9` and `test 10..`.
#
# Feasibility (speed <= 1 per step, 15 steps per training edge, 60 per test episode):
# the start lies within 0.42 of (0.5 i, 0); the distance left to the goal's disc is
# 7.6-8.4 in training and stays under 54 (0.9 x 60 steps) through instance 115, so
# instances 0..115 are reachable in a test episode.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 122 (123, 120, 121, 123,
# 122; with ir_stop = off, 123, 120, 123, 122, 123); genrl-ir before the goal frame and
# the waypoint detours (1a18cb4), All / 13; genrl, the paper's algorithm at its default
# settings (run at 95d1505), All / 20; genrl with kappa_template = io_biases and
# kappa_noise = 0.2 All / 8 (9, 7, 17, 4, 8).

env car2d

pred goal = reach((4, 8), 1)

task reach_init {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_init shift (0.5, 0)
}

train 0..5
test 6..
