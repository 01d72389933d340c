# 1-reach with a moving initial distribution, a moving goal and a fixed obstacle.
#
# Reproduces: GenRL paper, appendix Fig. 20b ("1-Reachability Inductive task with moving
# initial distribution and goal point: b) with obstacle") and appendix Table 3 (last row).
#
# The car starts near the origin and must come within 1 of (4, 8) while always staying
# out of the obstacle [1, 5] x [3, 5].  Start and goal move 0.5 to the right per
# instance; the obstacle does not, so the detour it forces shrinks as i grows and
# vanishes from instance 7 on.  One edge in the abstract graph.
#
# Paper's numbers (GenRL, appendix Table 3, |T| = 6): all training instances,
# 8 unseen after every iteration count (200 to 1000).
# Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (speed <= 1, 15 steps per training edge, 60 per test episode): 8.4-9.8
# left to the goal's disc in every instance; start and goal never touch the obstacle.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 200 (200, 200, 200, 200,
# 200); genrl-ir before the goal frame and the waypoint detours (1a18cb4), All / 1;
# genrl, the paper's algorithm at its default settings (run at 95d1505), 5/6 / 0; genrl
# with kappa_template = io_biases and kappa_noise = 0.2 All / 0 (12, 0, 0, 0, 0).

env car2d

region obs = box((1, 3), (5, 5))

pred goal = reach((4, 8), 1)

task reach_both_obs {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(obs)
    update_pred goal shift (0.5, 0)
    update_init shift (0.5, 0)
}

train 0..5
test 6..
