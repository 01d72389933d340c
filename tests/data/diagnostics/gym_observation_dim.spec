# issue 13: MountainCar's observation is (position, velocity): there is no component 5
env gym("MountainCarContinuous-v0", power = 0.0015)
pred top = above(5, 0.45)
task climb {
    spec achieve top
}
