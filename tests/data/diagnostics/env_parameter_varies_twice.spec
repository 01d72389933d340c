env pendulum(m = 1 + 0.1 * i)
pred up = reach_angle(0, 0.1)
task swing {
    spec achieve up
    update_env m += 0.1
    update_env l = l + m
}
