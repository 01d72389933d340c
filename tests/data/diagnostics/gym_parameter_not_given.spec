# a gym parameter changed by update_env needs its instance-0 value on the env line
env gym("MountainCarContinuous-v0", power = 0.0015)
pred top = above(0, 0.45)
task climb {
    spec achieve top
    update_env max_speed += 0.01
}
