env car2d()
pred goal = reach((4, 5), 1)
task t {
    spec repeat i + 1 { achieve goal }
}
