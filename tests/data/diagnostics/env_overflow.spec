# issue 12: the environment probe of spectrl run, made by check too
env cartpole(length = 1e300)
pred up = hold_angle(0, 0.2, 5)
task balance {
    spec achieve up
}
