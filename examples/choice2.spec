# Choice(2): two levels of choice, each with a moving goal.
#
# Reproduces: GenRL paper, Fig. 8 ("Two levels of choice with moving goal"), Fig. 29
# (its trajectories), Table 2 (third row) and appendix Table 6 (third row).
#
# choice_goal.spec stacked on itself: the appendix's Choice(l),
#   ((achieve (g_k1 or g_k2); achieve goal_k) for k = 1..l) always avoid(obs),
# with l = 2.  Level k has a wall wall[k] = [1.5, 7.5] x [12 k - 7, 12 k - 5], passed on
# the left through g[k, 1] (around (0, 12 k - 6)) or on the right through g[k, 2]
# (around (9, 12 k - 6)), then the level's goal goal[k] (around (i, 12 k)), vertically
# above the start; radius 1 everywhere.  The start and both goals move 1 to the right
# per instance; the walls and the intermediate goals stay.  At each level g[k, 1] is
# the closer way for instances 0..4 and g[k, 2] from 5 on: two guards (i <= 4).
#
# `level[k]` is a named family of specs; `repeat k in 1..levels { level[k] }` unrolls to
# level[1]; level[2], so the abstract graph is two diamonds in sequence:
# 0 -> {1, 2} -> 3 -> {4, 5} -> 6 (7 vertices, 8 edges).  Each level avoids its own wall
# (`ensuring` inside level[k]); the paper writes one global `always avoid(obs)`, which
# is the same here because a level's path never comes near the other level's wall.
# Edit `const levels = 2` for Choice(l) with more levels (each 12 higher).
#
# Paper's numbers (GenRL, |T| = 6): all training instances, 5 unseen, guards (i <= 4),
# (i <= 4) (Table 2); appendix Table 6: FAIL after 200 iterations, 4 after 400, best 5
# (600-1000), guards (i <= 5), (i <= 5).
# Here: train 0..5, open test range (until five consecutive failures).
#
# Feasibility (speed <= 1, 15 steps per training edge, 60 per test episode): along the
# shorter branches each leg leaves 5.4-7.2 to the next disc in instances 0..13 (whole
# path 23.4-28.3); the whole path stays under 54 (0.9 x 60 steps) through instance 21.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 18 (18, 18, 18, 18, 18);
# genrl-ir before the goal frame and the waypoint detours (1a18cb4), All / 3; genrl, the
# paper's algorithm at its default settings (run at 95d1505), All / 0; genrl with
# kappa_template = io_biases and kappa_noise = 0.2 All / 1 (1, 2, 1, 1, 0).

env car2d

const levels = 2

region wall[k] = box((1.5, 12 * k - 7), (7.5, 12 * k - 5))

pred g[k, c] = reach((9 * c - 9, 12 * k - 6), 1)
pred goal[k] = reach((0, 12 * k), 1)

spec level[k] = (achieve g[k, 1] or achieve g[k, 2]); achieve goal[k] ensuring avoid(wall[k])

task choice2 {
    init normal((0, 0), 0.3)
    spec repeat k in 1..levels { level[k] }
    update_pred goal shift (1, 0)
    update_init shift (1, 0)
}

train 0..5
test 6..
