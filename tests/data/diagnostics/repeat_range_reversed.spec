env car2d()
pred goal[j] = reach((j, 0), 1)
task t {
    spec repeat k in 3..1 { achieve goal[k] }
}
