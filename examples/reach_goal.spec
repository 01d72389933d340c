# 1-reach with a moving goal, initial distribution stationary.
#
# Reproduces: GenRL paper, appendix Fig. 19a ("1-Reachability Inductive Task with
# moving goal point: a) without obstacle") and appendix Table 3 (second row).
#
# The car starts near the origin and must come within 1 of the goal, which starts at
# (4, 8) and moves 0.5 to the right per instance:
# update_pred(reach(g)) = reach(g + (0.5, 0)).  One edge in the abstract graph.
#
# Paper's numbers (GenRL, appendix Table 3, |T| = 6): all training instances,
# best 21 unseen (after 200 iterations; 10 after 1000).
# Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (speed <= 1 per step, 15 steps per training edge, 60 per test episode):
# the distance left to the goal's disc is 8.4-9.7 in training and stays under 54
# through instance 99 (goal at (53.5, 8)).
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 107 (107, 106, 107, 106,
# 107, the same with ir_stop = off); genrl-ir before the goal frame and the waypoint
# detours (1a18cb4), All / 83; genrl, the paper's algorithm at its default settings (run
# at 95d1505), All / 5; genrl with kappa_template = io_biases and kappa_noise = 0.2 All
# / 6 (2, 4, 15, 10, 6).

env car2d

pred goal = reach((4, 8), 1)

task reach_goal {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..
