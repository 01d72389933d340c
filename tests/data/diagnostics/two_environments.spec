env car2d()
env arm2link()
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
