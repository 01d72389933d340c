env arm2link(10, 10)
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
