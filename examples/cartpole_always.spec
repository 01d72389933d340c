# CartPole as a pure safety task: `always`, with a pole that grows with the instance index.
#
# Not a paper benchmark: it shows `always b` and an environment parameter written as an
# expression of `i`.  `always upright` is SPECTRL's `achieve true ensuring upright`: every
# state of the episode keeps the pole within 0.2 rad of vertical (gymnasium's own
# CartPole-v1 gives up at 0.2095 rad), for the whole test episode.  Its abstract graph is
# one edge 0 -> 1 whose target and safety are `upright`; the final vertex keeps `upright`,
# so the edge's policy runs to the end of the episode and must hold the pole all along.
#
# `length` (gymnasium's half pole length) is 0.4 (i + 1), as in examples/cartpole.spec,
# where it is written `update_env length += 0.4`; here the env line says it directly.
# A longer pole falls more slowly, so it is not harder to hold; the pole starts within
# 0.05 of upright.
#
# Measured (spectrl bench --methods genrl-ir --seeds 5, the default method at its default
# settings): no instance is solved, train 0/5 and unseen 0 on every seed; holding the pole
# within 0.2 rad for the whole episode is not learned here yet.

env cartpole(length = 0.4 + 0.4 * i)

pred upright = hold_angle(0, 0.2)

task keep_up {
    spec always upright
}

train 0..4
test 5..
