# NReachObs(n): reach n goals in sequence around obstacles, start and goals moving.
#
# Reproduces: GenRL paper, appendix Fig. 23b ("N-Reachability Inductive Task: b) with
# obstacle"), Fig. 27 (the NReachObs(3) trajectories) and appendix Table 5.
#
# As nreach.spec (goals g[k] around (5 k, 5 k), radius 1, start and goals moving 0.5 to
# the right per instance), plus a fixed bar obs[k] = [5 k - 4.5, 5 k + 2] x [5 k - 3,
# 5 k - 2] across leg k (from g[k - 1], or the start, to g[k]).  The bars do not move,
# so they block the straight legs of instances 0..9 and force a detour; later the legs
# pass to the right of them.  Leg k must avoid bar k: `achieve g[k] ensuring
# avoid(obs[k])`.  (The paper writes one global `always avoid(obs)`; here a leg's path
# never comes near another leg's bar, whose y-range lies strictly between other legs,
# so the per-leg form keeps the task for any n without listing n obstacles.)
#
# n is a constant: edit `const n = 3` to get NReachObs(1) ... NReachObs(5).
#
# Paper's numbers (GenRL, appendix Table 5, |T| = 6, all training instances succeed),
# best unseen for n = 1..5: 8, 8, 6, 5, 5.
# Here: train 0..5 (|T| = 6), open test range (until five consecutive failures).
#
# Feasibility (speed <= 1, 15 steps per training edge, 60 per test episode): with the
# detours each leg leaves 7.7-9.4 to the next disc; the whole path is at most 46.5 for
# n = 5 (instances 2 and 3) and under 54 for every instance; no goal disc or start
# overlaps a bar.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 200 (200, 200, 200, 200,
# 200); genrl-ir before the goal frame and the waypoint detours (1a18cb4), All / 0;
# genrl, the paper's algorithm at its default settings (run at 95d1505), 1/6 / 0; genrl
# with kappa_template = io_biases and kappa_noise = 0.2 All / 0 (1:0, 0, 0, 0, 1:0).

env car2d

const n = 3

region obs[k] = box((5 * k - 4.5, 5 * k - 3), (5 * k + 2, 5 * k - 2))

pred g[k] = reach((5 * k, 5 * k), 1)

task nreach_obs {
    init normal((0, 0), 0.3)
    spec repeat k in 1..n { achieve g[k] ensuring avoid(obs[k]) }
    update_pred g shift (0.5, 0)
    update_init shift (0.5, 0)
}

train 0..5
test 6..
