# Tower destacking onto a tower on the opposite side of the arm.
#
# Reproduces: GenRL paper, the appendix's "Pick and Vertical Stack - Opposite Side"
# (attributed there to Fig. 11, whose caption reads "Pick and Vert. Stack: Same Side";
# the section 6 text calls it "stacking on opposite sides") and the arm results of
# Figs. 13-14.
#
# As tower.spec, with the target tower mirrored to the other side of the base: arm
# l1 = l2 = 10, blocks w x w with w = 2, source[j] = [2, 4] x [w j, w j + w] (h = 8
# blocks, gripped from just above: the top one at source[h]), target[j] = [-4, -2] x
# [w j, w j + w].  Instance i starts at source[h - i], puts the block on target[i] and
# goes back to source[h - 1 - i].  Every leg swings the arm across the base.
# Abstract graph: 0 -> 1 -> 2.
#
# Paper's numbers: 8 blocks; train on the top four (instances 0..3), test on the other
# four (4..7); GenRL moves all 4 training and all 4 unseen blocks (Figs. 13-14).
#
# Feasibility (elbow-up inverse kinematics, 15 steps per training edge, 60 per test
# episode): every box corner lies 2.0-18.4 from the base (reach 0..20); the towers
# stand close to the base so that the swing across takes 2.3-10.3 joint steps of
# 0.2 rad per leg, at most 18.5 for a whole instance.  Instances 0..7 are all feasible.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 4 (4, 4, 4, 4, 4; with
# ir_stop = off, 4, 4, 4, 3, 2); genrl, the paper's algorithm at its default settings
# (run at 09df955), All / 0; genrl with kappa_template = io_biases and kappa_noise = 0.2
# 3/4 / 0 (0, 1:0, 3:0, 3:0, 0).

env arm2link(l1 = 10, l2 = 10)

const h = 8
const w = 2

pred source[j] = inside(box((2, w * j), (2 + w, w * j + w)))
pred target[j] = inside(box((-4, w * j), (-4 + w, w * j + w)))

task tower_opposite {
    init normal(center(source[h]), 0.3)
    spec achieve target[0]; achieve source[h - 1]
    update_pred source[j] -> source[j - 1]
    update_pred target[j] -> target[j + 1]
    update_init shift (0, -w)
}

train 0..3
test 4..7
