env car2d(noise = 0.1, noise = 0.2)
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
