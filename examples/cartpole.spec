# CartPole with a growing pole: balance the pole, instance i with a pole 0.4 longer.
#
# Reproduces: GenRL paper, appendix "OpenAI Gym Classic Control Benchmarks: Cartpole",
# Table 7 (first row) and Fig. 15 ("Classical control benchmarks on Unseen").
#
# The built-in cartpole is gymnasium's CartPole-v1 physics, batched, without the
# termination (the spec decides success); an action > 0 pushes right with force 10,
# otherwise left.  The pole starts within 0.05 of upright (gymnasium's reset).
# The paper's holdpole(goal) = (|theta - goal| < eps for time t) is
# hold_angle(0, 0.05, 10): the pole angle has stayed within 0.05 rad of upright for
# the last 10 states (0.2 s).  The induction is on the environment, not the spec:
# `length` (gymnasium's half pole length) starts at 0.4 and grows by 0.4 per instance,
# so the training instances 0..4 have lengths 0.4, 0.8, ..., 2.0 (the paper's training
# range) and instance i has length 0.4 (i + 1).  Abstract graph: one edge 0 -> 1.
#
# Paper's numbers (GenRL, Table 7, |T| = 5): best 14 unseen (after 400 iterations;
# 9, 11, 11, 12 after 100, 200, 300, 500).
# Here: train 0..4, open test range (until five consecutive failures).
#
# Feasibility: a hold of 10 states fits the 15-step training episode and the 60-step
# test episode.  Measured on the built-in environment: the bang-bang rule "push
# towards theta + 0.3 theta_dot" satisfies the spec within 15 steps from every start
# for every length 0.4..6.0 (instances 0..14); a random policy from 30% of the starts
# (length 0.4), always pushing right from none.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 200 (200, 200, 200, 200,
# 200); genrl, the paper's algorithm at its default settings (run at 09df955), All / 200;
# genrl with kappa_template = io_biases and kappa_noise = 0.2 All / 200 (200, 200, 200,
# 200, 200).

env cartpole(length = 0.4)

pred upright = hold_angle(0, 0.05, 10)

task balance {
    spec achieve upright
    update_env length += 0.4
}

train 0..4
test 5..
