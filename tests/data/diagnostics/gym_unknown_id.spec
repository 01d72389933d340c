env gym("MountainCarContinuos-v0")
pred top = above(0, 0.45)
task climb {
    spec achieve top
}
