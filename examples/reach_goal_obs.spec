# 1-reach with a moving goal and an obstacle, initial distribution stationary.
#
# Reproduces: GenRL paper, appendix Fig. 19b ("1-Reachability Inductive Task with
# moving goal point: b) with obstacle") and appendix Table 3 (fifth row).
#
# The car starts near the origin and must come within 1 of the goal (4, 8) + (0.5 i, 0)
# while always staying out of the obstacle [1, 5] x [3, 5] (fixed), which blocks the
# straight path of the training instances.  One edge in the abstract graph.
#
# Paper's numbers (GenRL, appendix Table 3, |T| = 6): all training instances,
# best 15 unseen (after 200 iterations).
# Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (speed <= 1, 15 steps per training edge, 60 per test episode): the path
# around the obstacle leaves 9.0-10.8 to the goal's disc in training; the goal moves
# along y = 8, never into the obstacle, and the path stays under 54 through instance 99.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 106 (105, 105, 107, 107,
# 106; with ir_stop = off, 106, 107, 107, 107, 106); genrl-ir before the goal frame and
# the waypoint detours (1a18cb4), All / 2; genrl, the paper's algorithm at its default
# settings (run at 95d1505), 5/6 / 0; genrl with kappa_template = io_biases and
# kappa_noise = 0.2 All / 1 (9, 1, 1, 1, 1).

env car2d

region obs = box((1, 3), (5, 5))

pred goal = reach((4, 8), 1)

task reach_goal_obs {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(obs)
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..
