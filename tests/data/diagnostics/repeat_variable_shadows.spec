env car2d()
pred goal = reach((5, 5), 1)
pred g[j] = reach((j, 0), 1)
task t {
    spec repeat j in 0..2 { repeat j in 0..1 { achieve g[j] } }
}
