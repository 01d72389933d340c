env cartpole()
task t {
    spec achieve hold_angle(0, 0.1, 20)
    update_env lenght += 0.4
}
