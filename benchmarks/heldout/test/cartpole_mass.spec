# Held-out family: balance a cart-pole whose pole gets heavier per instance (env-parameter
# induction).
env cartpole(masspole = 0.1)

pred upright = hold_angle(0, 0.05, 10)

task cartpole_mass {
    spec achieve upright
    update_env masspole += 0.1
}

train 0..4
test 5..
