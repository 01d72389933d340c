# Pendulum with a growing mass: swing the pendulum up, instance i 0.1 heavier.
#
# Reproduces: GenRL paper, appendix "OpenAI Gym Classic Control Benchmarks: Pendulum",
# Table 7 (second row) and Fig. 15 ("Classical control benchmarks on Unseen").
#
# The built-in pendulum is gymnasium's Pendulum-v1 physics, batched: it starts at a
# random angle in [-pi, pi] with angular velocity in [-1, 1], the torque is at most 2.
# The paper's reachtheta(goal) = (|theta - goal| < eps) with the goal upright is
# reach_angle(0, 0.1): the angle, wrapped to [-pi, pi), is within 0.1 rad of 0.  The
# induction is on the environment: the mass m starts at 1.0 and grows by 0.1 per
# instance, so the training instances 0..4 have m = 1.0..1.4 (the paper's training
# range).  Abstract graph: one edge 0 -> 1.
#
# Paper's numbers (GenRL, Table 7, |T| = 5): best 12 unseen (after 500 iterations;
# 9, 8, 10, 9 after 100, 200, 300, 400).
# Here: train 0..4, open test range (until five consecutive failures).
#
# Horizons: the paper's 15 steps per training episode are 0.75 s of simulated time; a
# pendulum hanging down cannot swing up in that time (the torque is too weak to lift
# it directly, it must pump energy in), so this file trains on 100-step episodes and
# tests on gymnasium's own 200-step ones.  Feasibility, measured on the built-in
# environment: a hand-written energy-pumping controller reaches upright within 100
# steps from more than 92% of the starts for every m up to 2.2 (instance 12), and
# within 200 steps from all of them up to m = 2.8 (instance 18); within 15 steps, from
# only 5-11%.
#
# The window: the paper gives no epsilon for reachtheta; 0.1 rad (under 6 degrees) is
# kept because it asks for an upright pendulum, not one that swings past the top.  It
# is also why instance 3 (m = 1.3) fails on 4 of 5 seeds at about 0.87 success: in the
# failed rollouts (all 129 of 1000 on seed 0, measured) the pendulum swings over the
# top at about 8 rad/s, 0.4 rad per 0.05 s step, so no observed state lands inside the
# 0.2 rad-wide window; a window wide enough to catch those would count a pendulum that
# flies over the top as upright.  Instances 0-2 and 4 pass, and so do the unseen
# instances from 5 on (32-37 of them on seeds 0, 2, 3, 4).
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, 4/5 / 37 (4:32, 16, 4:37, 4:37,
# 4:37); genrl, the paper's algorithm at its default settings (run at 09df955), 4/5 / 37;
# genrl with kappa_template = io_biases and kappa_noise = 0.2 All / 15 (4:26, 15, 14, 8,
# 17).

env pendulum(m = 1.0)

pred upright = reach_angle(0, 0.1)

task swing_up {
    spec achieve upright
    update_env m += 0.1
}

train 0..4
test 5..

learn {
    horizon = 100
    test_horizon = 200
}
