# NReachObs(n) on the car with inertia: reach n goals in sequence around obstacles,
# start and goals moving.
#
# Ports: examples/nreach_obs.spec (GenRL paper, appendix Fig. 23b, Fig. 27 and appendix
# Table 5) from car2d to inertia_car: the same geometry and update rules, but the
# action is an acceleration, so each leg after the first starts with the speed the car
# had when it reached the previous goal.
#
# As nreach_obs.spec: goals g[k] around (5 k, 5 k), radius 1, start (at rest) and goals
# moving 0.5 to the right per instance, and a fixed bar obs[k] = [5 k - 4.5, 5 k + 2] x
# [5 k - 3, 5 k - 2] across leg k (from g[k - 1], or the start, to g[k]).  The bars do
# not move, so they block the straight legs of instances 0..9 and force a detour; later
# the legs pass to the right of them.  Leg k must avoid bar k: `achieve g[k] ensuring
# avoid(obs[k])` (the per-leg form of the paper's global `always avoid(obs)`, as in
# nreach_obs.spec).
#
# n is a constant: edit `const n = 3` to get NReachObs(1) ... NReachObs(5).
#
# Paper's numbers (car2d original; GenRL, appendix Table 5, |T| = 6, all training
# instances succeed), best unseen for n = 1..5: 8, 8, 6, 5, 5.  The paper has no car
# with inertia.
# Here: train 0..5 (|T| = 6), open test range (until five consecutive failures).
#
# Feasibility (inertia_car defaults; full acceleration from rest covers at most 12.8 in
# the 15 steps of a training edge and 57.8 in the 60 of a test episode): with the
# detours each leg leaves 7.7-9.4 to the next disc; the whole path is at most 46.5 for
# n = 5 (instances 2 and 3) and under 54 for every instance, counted along straight
# legs (turning with speed costs more); no goal disc or start overlaps a bar.
#
# Horizons: a training edge has 30 steps (not car2d's 15): with car2d's 15 no method's
# rollouts reached the first or second goal of instance 0 (planner, genrl-ir and genrl,
# 3 seeds each), since a turn with speed costs steps. Measured with 30 (seed 0): the
# planner and genrl-ir still never reach instance 0's first goal round its bar (genrl-ir
# with `--set ir_detour=1.5`: 3/6 training instances, 0 unseen). The open problem of the
# inertia rows: turning round a box at speed.

env inertia_car

const n = 3

region obs[k] = box((5 * k - 4.5, 5 * k - 3), (5 * k + 2, 5 * k - 2))

pred g[k] = reach((5 * k, 5 * k), 1)

task inertia_nreach_obs {
    init normal((0, 0), 0.3)
    spec repeat k in 1..n { achieve g[k] ensuring avoid(obs[k]) }
    update_pred g shift (0.5, 0)
    update_init shift (0.5, 0)
}

train 0..5
test 6..

learn {
    horizon = 30
}
