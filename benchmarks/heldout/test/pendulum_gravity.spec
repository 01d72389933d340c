# Held-out family: swing a pendulum up under gravity growing per instance (env-parameter
# induction).
env pendulum(g = 8.0)

pred upright = reach_angle(0, 0.1)

task pendulum_gravity {
    spec achieve upright
    update_env g += 0.5
}

train 0..4
test 5..

learn {
    horizon = 100
    test_horizon = 200
}
