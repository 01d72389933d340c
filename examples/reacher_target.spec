# Reacher with a moving target: gymnasium's MuJoCo Reacher-v5 by id, the target moving
# along an arc, 0.3 rad per instance.
#
# No paper counterpart (issue 32: MuJoCo through gymnasium).  Needs the mujoco extra
# (pip install 'spectrl_dsl[mujoco]').
#
# The two-link arm (links 0.1 and 0.11, so the fingertip reaches 0.21 from the
# shoulder) starts from gymnasium's reset: joint angles within 0.1 of 0, the
# fingertip near (0.21, 0).  Gymnasium draws the target at random; here the reset
# parameters target_x and target_y put it where instance i's predicate is: at
# radius r = 0.15, angle w * i (the adapter writes them into the target's joints,
# qpos[2:4], with set_state after the reset; docs/environments.md, "Any gymnasium
# id").  The fingertip must come within 0.02 of it (the `position` of Reacher is the
# fingertip, obs[8:10] + obs[4:6]).  Abstract graph: one edge 0 -> 1.
#
# Training instances 0..4 cover angles 0 to 1.2 rad; the test range 5..20 goes on
# round the circle to 6.0 rad (0.28 short of a full turn), so the unseen instances
# behind the shoulder (about 8..16) ask the most of the policy.
#
# Feasibility: the circle of radius 0.15 lies inside the arm's reach (0.01 to 0.21)
# everywhere; the episodes are gymnasium's 50 steps (1 s of simulated time).
#
# Measured here (seed 0, train / unseen; 2 CPUs shared with other jobs, so the wall times
# are long): genrl-ir, the default method, All / 9 (instances 5, 6, 12, 13, 15, 16, 18-20;
# 2 min 41 s CPU, 6 min 14 s wall; with ir_samples = 0, All / 4: 5, 6, 19, 20, 41 s CPU);
# genrl, the paper's algorithm, 3/5 / 0 (instance 4 dropped as infeasible; 57 s CPU,
# 4 min 49 s wall).  The learn block keeps ARS small: the MuJoCo adapter steps about 6k
# states per second.

const r = 0.15
const w = 0.3

env gym("Reacher-v5", target_x = r * cos(w * i), target_y = r * sin(w * i))

pred at_target = reach((r * cos(w * i), r * sin(w * i)), 0.02)

task reacher_target {
    spec achieve at_target
}

train 0..4
test 5..20

learn {
    horizon = 50
    test_horizon = 50
    iterations = 60
    directions = 8
    top_directions = 4
    train_rollouts = 2
    rollouts = 100
    edge_rollouts = 50
}
