# PointMaze with a moving goal: gymnasium-robotics' PointMaze_UMaze-v3 by id, the goal
# moving one cell per instance along the U.
#
# No paper counterpart (issue 32: MuJoCo through gymnasium).  Needs the mujoco extra
# (pip install 'spectrl_dsl[mujoco]').
#
# The U-maze's map (1 = wall), cell (row, col) at (x, y) = (col - 2, 2 - row):
#
#     1 1 1 1 1        start (1, 1) at (-1, 1); the free cells form a U around the
#     1 S . . 1        wall cells (2, 1) and (2, 2), the box (-1.5, -0.5)..(0.5, 0.5)
#     1 1 1 . 1
#     1 . . . 1
#     1 1 1 1 1
#
# The ball (radius 0.1) starts in cell (1, 1) and must come within 0.5 of the centre of
# instance i's goal cell: along the U, (1, 2), (1, 3), (2, 3), (3, 3), (3, 2), (3, 1) for
# i = 0..5, written as expressions of i on the env line (abs makes the two bends; the
# row and column stay at (3, 1) from instance 5 on).  The env parameters goal_row and
# goal_col are the cell gymnasium-robotics' reset places the goal in (its
# options={"goal_cell": ...}; reset_row/reset_col the start), so the observation's
# desired_goal is where the predicate is, up to gymnasium's position noise of 0.25 per
# axis (position_noise_range, the start's noise too): always inside the predicate's
# disc (0.25 * sqrt 2 < 0.5).  The observation is flattened as
# observation (x, y, vx, vy), achieved_goal, desired_goal; `position` is the
# achieved_goal, the ball's (x, y).  `ensuring avoid(wall)` costs nothing (the ball
# cannot enter the wall) but tells genrl-ir where the wall is: its policies read the
# vector to the next waypoint around the wall grown by ir_detour = 0.3, so the waypoints
# (0.8, 0.8) and (0.8, -0.8) lie in the corridor's corners.  Abstract graph: one edge
# 0 -> 1.
#
# Training instances 0..3 take the first bend (right, then down); the unseen 4 and 5 need
# the second (left along the bottom corridor), the longest way round.
#
# Feasibility: the action is a force (gear 100 on a 4.2 kg ball, at most 24 m/s^2), the
# speed is clipped at 5 m/s, 0.01 s per step: the 6 m round the U to cell (3, 1) takes
# at least 120 steps; training edges have 200, test episodes 400.
#
# Cells are integers: genrl-ir's ir_samples (training on real-valued indices) is off.
#
# Measured here (seed 0, train / unseen; 2 CPUs shared with other jobs, so the wall times
# are long): genrl-ir, the default method, All / 0 (instances 4 and 5 at 0.00: the ball
# gets to the second corner, not round it; 2 min 32 s CPU, 4 min 37 s wall); genrl, the
# paper's algorithm, All / 0 (1 min 53 s CPU, 3 min 58 s wall).  Neither turns the second
# bend it never trained on: genrl-ir's policies also read goal_row and goal_col, and the
# row-3 cells of instances 4 and 5 pair them in ways training never saw.  The goal moving
# the other way (from (3, 1) towards the start, train 0..2) gave genrl-ir 2/3 / 3: every
# unseen goal lies on the way to a trained one, but instance 0, the whole U from scratch,
# failed.

env gym("PointMaze_UMaze-v3", reset_row = 1, reset_col = 1, goal_row = 2 + (abs(i - 1) - abs(i - 3)) / 2, goal_col = 1 + (abs(i + 1) - abs(i - 1) - abs(i - 3) + abs(i - 5)) / 2)

region wall = box((-1.5, -0.5), (0.5, 0.5))

pred goal = reach(((abs(i + 1) - abs(i - 1) - abs(i - 3) + abs(i - 5)) / 2 - 1, (abs(i - 3) - abs(i - 1)) / 2), 0.5)

task pointmaze_goal {
    spec achieve goal ensuring avoid(wall)
}

train 0..3
test 4..5

learn {
    horizon = 200
    test_horizon = 400
    iterations = 60
    directions = 8
    top_directions = 4
    train_rollouts = 2
    rollouts = 100
    edge_rollouts = 50
    ir_detour = 0.3
    ir_samples = 0
}
