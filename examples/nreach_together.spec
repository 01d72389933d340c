# NReach(n) with the moves written where they happen: the instance index `i`.
#
# The same task as examples/nreach.spec (GenRL paper, appendix Fig. 23a, Table 4), said
# the other way.  nreach.spec writes the moves as update rules, one step per instance
# (`update_pred g shift (0.5, 0)`, `update_init shift (0.5, 0)`); here each goal and the
# start say where they are in instance i.  Because `i` is in the body of the family
# g[k], every goal of the staircase moves with one expression, and the two files compile
# to the same abstract graph and the same predicates at every instance
# (tests/ir/test_issue13_examples.py checks it): `spectrlc compile` prints
# reach((5 + 0.5*i, 5), 1), ... for both.
#
# n is a constant: edit `const n = 3` to get NReach(1) ... NReach(5).  Feasibility and
# the paper's numbers are those of examples/nreach.spec.

env car2d

const n = 3

pred g[k] = reach((5 * k + 0.5 * i, 5 * k), 1)

task nreach_together {
    init normal((0.5 * i, 0), 0.3)
    spec repeat k in 1..n { achieve g[k] }
}

train 0..5
test 6..
