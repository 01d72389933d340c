# 1-reach with a moving initial distribution and an obstacle, goal stationary.
#
# Reproduces: GenRL paper, Fig. 6 ("Moving initial distribution with obstacle"),
# appendix Fig. 18b, Table 1 (third row) and appendix Table 3 (fourth row).
#
# The car starts near the origin and must come within 1 of (4, 8) while always
# staying out of the square obstacle [1, 5] x [3, 5], which lies across the straight
# path of the first instances.  Each instance starts 0.5 further right; the goal and
# the obstacle stay put.  `ensuring avoid(obs)` conjoins the obstacle into the edge's
# target and safety predicates: one edge 0 -> 1.
#
# Paper's numbers (successful instances, GenRL):
#   appendix Table 3, |T| = 6: best 59 unseen (after 1000 iterations; 22 after 200);
#   Table 1, |T| = 10: all 10 training, 10 unseen (PSMP 1 / 1, Base2 6 / 1, Base3 9 / 0).
# This file uses the appendix's |T| = 6 (train 0..5) and the open test protocol; for
# Table 1's setting write `train 0..9` and `test 10..`.
#
# Feasibility (speed <= 1, 15 steps per training edge, 60 per test episode): the
# shortest path around the obstacle leaves 8.8-9.2 to the goal's disc in training; the
# start never touches the obstacle (it moves along y = 0) and the whole path stays under
# 54 through instance 115.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 122 (118, 122, 123, 122,
# 122; with ir_stop = off, 123, 118, 123, 122, 120); genrl-ir before the goal frame and
# the waypoint detours (1a18cb4), All / 10; genrl, the paper's algorithm at its default
# settings (run at 95d1505), All / 4; genrl with kappa_template = io_biases and
# kappa_noise = 0.2 All / 0 (3, 0, 0, 0, 0).

env car2d

region obs = box((1, 3), (5, 5))

pred goal = reach((4, 8), 1)

task reach_init_obs {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(obs)
    update_init shift (0.5, 0)
}

train 0..5
test 6..
