# issue 13: a misspelled induced parameter gets a did-you-mean and the real parameters
env gym("MountainCarContinuous-v0", power = 0.0035)
pred top = above(0, 0.45)
task climb {
    spec achieve top
    update_env powr += 0.0005
}
