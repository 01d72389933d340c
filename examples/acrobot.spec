# Acrobot with growing link masses: swing the tip above the bar, instance i with both
# links 0.1 heavier.
#
# Reproduces: GenRL paper, appendix "OpenAI Gym Classic Control Benchmarks: Acrobot",
# Table 7 (third row) and Fig. 15 ("Classical control benchmarks on Unseen").
#
# The built-in acrobot is gymnasium's Acrobot-v1 physics, batched (action in [-1, 1]
# rounded to the torque -1, 0 or +1); it starts hanging down, all four state
# components within 0.1 of 0.  The paper's reachtip(goal) asks the tip height
# -cos(t1) - cos(t1 + t2) to pass a threshold (the paper writes its absolute value);
# here tip_above(1.0) with gymnasium's own threshold of 1.0, the tip one link length
# above the pivot.  The induction is on the environment: both link masses start at
# 0.2 and grow by 0.1 per instance, so the training instances 0..4 have masses
# 0.2..0.6 (the paper's training range).  Abstract graph: one edge 0 -> 1.
#
# Paper's numbers (GenRL, Table 7, |T| = 5): best 10 unseen (after 500 iterations;
# 0, 6, 7, 9 after 100, 200, 300, 400).
# Here: train 0..4, open test range (until five consecutive failures).
#
# Horizons: one acrobot step is 0.2 s and a swing-up takes several pumping swings, far
# more than the paper's 15 training steps (3 s); this file trains on 200-step episodes
# and tests on gymnasium's own 500-step ones.  Feasibility, measured on the built-in
# environment: the hand-written rule "torque along the second joint's velocity" lifts
# the tip above 1.0 within 200 steps in 100%, 90%, 97% and 96% of the starts for link
# masses 0.2, 0.6, 1.0 and 1.4 (instances 0, 4, 8, 12); a random policy in 18% (0.2)
# and 0% (0.6).
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 27 (3:29, 27, 22, 31, 19);
# genrl, the paper's algorithm at its default settings (run at 09df955), All / 27; genrl
# with kappa_template = io_biases and kappa_noise = 0.2 1/5 / 0 (1:0, 5, 1:0, 1:0, 6).

env acrobot(link_mass_1 = 0.2, link_mass_2 = 0.2)

pred tip_up = tip_above(1.0)

task swing_up {
    spec achieve tip_up
    update_env link_mass_1 += 0.1
    update_env link_mass_2 += 0.1
}

train 0..4
test 5..

learn {
    horizon = 200
    test_horizon = 500
}
