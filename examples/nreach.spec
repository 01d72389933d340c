# NReach(n): reach n goals in sequence, start and goals all moving.
#
# Reproduces: GenRL paper, appendix Fig. 23a ("N-Reachability Inductive Task: a) without
# obstacle"), Fig. 25 (the NReach(3) trajectories) and appendix Table 4.
#
# The car starts near the origin and visits g[1], ..., g[n] in order, g[k] the disc of
# radius 1 around (5 k, 5 k): a staircase of n legs of length 7.1.  Each instance
# moves the start and every goal 0.5 to the right (update_init shift, and
# update_pred shift on the whole family g).  `repeat k in 1..n { achieve g[k] }` is
# achieve g[1]; ...; achieve g[n]: a chain of n edges 0 -> 1 -> ... -> n.
#
# n is a constant: edit `const n = 3` to get NReach(1) ... NReach(5).
#
# Paper's numbers (GenRL, appendix Table 4, |T| = 6, all training instances succeed),
# best unseen for n = 1..5: 13, 13, 9, 6, 5.
# Here: train 0..5 (|T| = 6), open test range (until five consecutive failures).
#
# Feasibility (speed <= 1, 15 steps per training edge, 60 per test episode): the
# geometry is the same in every instance; each leg leaves 6.5-7.1 to the next disc and
# the whole path is 6.5 + 7.1 (n - 1), at most 34.8 for n = 5: every instance of every
# n in 1..5 is reachable.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 200 (200, 200, 200, 200,
# 200); genrl-ir before the goal frame and the waypoint detours (1a18cb4), All / 200;
# genrl, the paper's algorithm at its default settings (run at 95d1505), All / 3; genrl
# with kappa_template = io_biases and kappa_noise = 0.2 All / 3 (3, 5, 3, 3, 7).

env car2d

const n = 3

pred g[k] = reach((5 * k, 5 * k), 1)

task nreach {
    init normal((0, 0), 0.3)
    spec repeat k in 1..n { achieve g[k] }
    update_pred g shift (0.5, 0)
    update_init shift (0.5, 0)
}

train 0..5
test 6..
