# Pendulum whose length grows with its mass: an induced parameter that reads another.
#
# Not a paper benchmark: it shows `update_env` rules that read each other.  The mass m
# starts at 1.0 and grows by 0.1 per instance, as in examples/pendulum.spec; the length l
# (gymnasium's Pendulum-v1 `l`, 1.0 by default) grows by a tenth of the mass of the
# instance it grows from.  Every rule reads the parameters of instance i, so
#
#     m_i = 1 + 0.1 i,    l_{i+1} = l_i + 0.1 m_i,    l_i = 1 + 0.1 i + 0.005 i (i - 1)
#
# and the training instances 0..4 have l = 1.0, 1.1, 1.21, 1.33, 1.46.  `spectrlc compile`
# prints m in closed form and l as the iteration of both rules (instance i costs i steps
# of them, about a microsecond each).  Abstract graph: one edge 0 -> 1.
#
# Horizons as in examples/pendulum.spec (a hanging pendulum must pump energy in to swing
# up: 100-step training episodes, gymnasium's 200-step test episodes).  A longer, heavier
# pendulum needs more swings with the same torque limit of 2; how many instances a
# generator solves has not been measured for this file.

env pendulum(m = 1.0)

pred upright = reach_angle(0, 0.1)

task swing_up_growing {
    spec achieve upright
    update_env m += 0.1
    update_env l = l + 0.1 * m
}

train 0..4
test 5..

learn {
    horizon = 100
    test_horizon = 200
}
