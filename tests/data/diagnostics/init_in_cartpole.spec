env cartpole()
task t {
    init normal((0, 0), 0.05)
    spec achieve hold_angle(0, 0.1, 20)
}
